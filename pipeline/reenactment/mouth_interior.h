#pragma once
// The inside of an animated head's open mouth: upper teeth under the upper lip, a dark throat
// below. The faces that fill the mouth opening (geometry::FaceTopology::mouth_fill, subdivided)
// get vertices of their own, copies of theirs at the same places, whose texture coordinates
// address a patch painted into a corner of the texture that the face chart leaves unused: across
// the patch runs the mouth from corner to corner, down it the gap from upper lip to lower lip.
// A closed mouth hides the fill (it has no area); an opening one shows teeth first, then the
// throat. The face mesh read a thin dark gap as lips pressed together: with teeth the stylized
// head's mouth opening followed a softly speaking shared clip better on the results they were
// chosen on (Obama x Mona Lisa, mouth r 0.69 to 0.79), not on two others (README); they are
// kept because an open mouth looks like one. Torch-free.

#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"

namespace p3d::reenactment {

struct MouthInterior {
  render::Mesh mesh;        // the input mesh, the copies appended, the fill faces on the copies
  std::vector<int> copied;  // per appended vertex, the input vertex it copies
  // Per-vertex rows (positions, displacements) of the input mesh with the copies' rows appended.
  render::Vertices extend(const render::Vertices& rows) const;
};

// `mesh` is a face mesh (468 points) or one subdivided from it (mouth fill faces last, each
// split into the same number of faces). Throws p3d::Error(kInvalidArgument) for another mesh.
MouthInterior add_mouth_interior(const render::Mesh& mesh);

// The texture with the mouth's patch painted in (8-bit, 3 channels).
cv::Mat paint_mouth_interior(const cv::Mat& texture);

}  // namespace p3d::reenactment
