#pragma once
// The canonical texture t_x: the photo projected into the mesh's UV layout. Each texel blends
// the photo's colour of its own surface point with that of its mirror texel across the layout's
// vertical centre line (the face-mesh UV layout is left-right symmetric about u = 0.5), by how
// squarely the photo sees each: a side the photo sees only at a grazing angle (the far cheek of
// a turned head, stretched over few pixels) takes the other side's colour where that one faces
// the photo better, with a smooth weight so no seam shows; a frontal face keeps its own colours.
// Texels neither side shows are filled by pull-push interpolation, so no texel is left black;
// so are the texels of the chart's rim whose colour is not the face's skin (rim_fill.h).

#include <opencv2/core.hpp>

#include "pipeline/geometry/rim_fill.h"
#include "pipeline/render/mesh.h"

namespace p3d::geometry {

struct TextureOptions {
  int size = 1024;           // texture width and height
  double min_facing = 0.2;   // cosine between normal and view below which the photo is not used
  double full_facing = 0.5;  // ... and from which a texel's own colour is used alone
  double depth_tolerance = 0.01;  // of the mesh's size: slack of the visibility test
  bool fill_rim = true;           // refill the rim's non-skin texels from the skin beside them
  RimOptions rim;
};

enum TexelSource : uint8_t { kTexelFilled = 0, kTexelMirrored = 1, kTexelPhoto = 2 };

struct CanonicalTexture {
  cv::Mat texture;               // CV_8UC3 BGR, size x size; row = v * size, column = u * size
  cv::Mat source;                // CV_8U, a TexelSource per texel
  double photo_fraction = 0;     // of the texels the mesh covers, the share mostly its own colour
  double mirrored_fraction = 0;  // ... and the share mostly its mirror texel's
  RimReport rim;                 // what the rim fill did (empty without it)
};

// The shares of a point's own photo colour (or position) and of its mirror point's, from the
// cosines at which the photo sees each (0 or less: not seen), as the texture blends them; both
// 0 where neither is seen.
struct MirrorBlend {
  double own = 0, mirror = 0;
};
MirrorBlend mirror_blend(double own, double mirror, double min_facing = 0.2,
                         double full_facing = 0.5);

// `mesh` is in the photo's frame (see mesh.h), `photo` 8-bit BGR. Throws
// p3d::Error(kInvalidArgument) for a bad mesh, photo or option.
CanonicalTexture project_texture(const render::Mesh& mesh, const cv::Mat& photo,
                                 const TextureOptions& options = {});

// Fills every texel with weight 0 from its neighbours by pull-push (weights CV_32F in [0, 1],
// image CV_32FC3); returns the filled image.
cv::Mat pull_push_fill(const cv::Mat& image, const cv::Mat& weight);

}  // namespace p3d::geometry
