#pragma once
// The face mesh guesses the depth and outline of the side a turned photo hardly sees, and
// guesses them badly: a real three-quarter photo's frontal shape came out lopsided. Each point
// of the head-frame mesh takes the mirror image of its mirror point where the photo sees that
// one more squarely, with the canonical texture's weights (mirror_blend), so the unseen side is
// shaped like the seen one and a frontal photo's face keeps its own asymmetry.

#include <vector>

#include "pipeline/render/mesh.h"

namespace p3d::geometry {

// `in_photo` is the mesh in the photo's frame (it looks along +z), `canonical` the same
// vertices turned into the frontal head frame (its sagittal plane is x = const), `mirror` each
// vertex's mirror vertex. Returns the canonical vertices with the unseen side filled; the plane
// is fitted to the vertices that are their own mirror. Throws p3d::Error(kInvalidArgument) for
// mismatched sizes.
render::Vertices fill_unseen_side(const render::Mesh& in_photo, const render::Vertices& canonical,
                                  const std::vector<int>& mirror);

}  // namespace p3d::geometry
