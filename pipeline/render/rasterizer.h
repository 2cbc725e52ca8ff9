#pragma once
// CPU rasterisation of a triangle mesh into per-pixel buffers: texture coordinates, coverage,
// depth and triangle id. Torch-free on purpose: the texture stage turns the uv buffer into a
// differentiable texture lookup, the geometry stage uses the same buffers to bake textures.

#include <opencv2/core.hpp>

#include "pipeline/render/camera.h"
#include "pipeline/render/mesh.h"

namespace p3d::render {

// One sample per pixel, at the pixel centres (pixel (i, j) is the point (i, j)).
struct SampleBuffers {
  cv::Mat triangle;     // CV_32S, index of the nearest face, -1 where none
  cv::Mat barycentric;  // CV_32FC2, weights of the face's 2nd and 3rd vertex (1st = 1 - sum)
  cv::Mat depth;        // CV_32F, interpolated screen z; +inf where empty
};

// Rasterises faces given by screen coordinates (N x 3: x, y in pixels, z depth) with a depth
// test. With cull_back_faces, faces whose normal points away from the viewer (+z) are skipped.
SampleBuffers rasterize(const Vertices& screen, const Faces& faces, int width, int height,
                        bool cull_back_faces = false);

struct RenderOptions {
  int supersample = 3;  // samples per pixel side; coverage is the covered fraction
  bool cull_back_faces = false;
  // Size of the texture the uv buffer addresses.
  int texture_width = 1024;
  int texture_height = 1024;
};

struct RenderBuffers {
  // CV_32FC2: texel coordinates (u * texture_width, v * texture_height), averaged over the
  // pixel's samples on the nearest surface (the nearest sample's face and the faces sharing a
  // vertex with it); texel (i, j) spans [i, i + 1) x [j, j + 1), so its centre is
  // (i + 0.5, j + 0.5). Zero where nothing is covered.
  cv::Mat uv;
  cv::Mat coverage;  // CV_32F in [0, 1]: fraction of the pixel's samples that hit the mesh
  cv::Mat depth;     // CV_32F: nearest depth among the pixel's samples, +inf where empty
  cv::Mat triangle;  // CV_32S: face of the nearest sample, -1 where empty
};

// Renders the mesh seen by the camera. Throws p3d::Error(kInvalidArgument) for a bad mesh,
// camera or option.
RenderBuffers render(const Mesh& mesh, const Camera& camera, const RenderOptions& options = {});

// Looks up an 8-bit texture (any channel count) through the uv buffer with bilinear
// filtering and blends it over `background` by coverage. The result has the texture's type.
cv::Mat shade(const RenderBuffers& buffers, const cv::Mat& texture,
              const cv::Scalar& background = cv::Scalar::all(0));
// The same over a background image of the view's size and the texture's type.
cv::Mat shade(const RenderBuffers& buffers, const cv::Mat& texture, const cv::Mat& background);

}  // namespace p3d::render
