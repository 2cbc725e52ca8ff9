#pragma once
// The complete 3D portrait (paper section 6.2): the person of the whole portrait (the matte of
// matting/person_matte.h, carried through the portrait's warp) as one mesh, a bust with hair
// and shoulders, not a face mask. No portrait depth network ships in a package here, so depth
// is derived: the matte's silhouette inflated (a rounded profile over its distance to the
// outline) and blended into the stylized face mesh's own depth across the face's feathered
// outline, so the seam has neither crack nor step. Its texture is the portrait picture, whose
// face is the stylized head drawn in and repainted with the rest. Torch-free.

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/portrait/portrait_stage.h"
#include "pipeline/render/mesh.h"

namespace p3d::portrait {

struct BustOptions {
  int grid_step = 4;         // portrait pixels between the mesh's vertices
  double inflation = 0.6;    // depth of the inflated profile per unit of its radius
  double min_person = 0.02;  // smallest matte area (share of the picture) taken for a person
};

struct BustResult {
  render::Mesh mesh;           // canonical head frame (as model.glb), UVs into `texture`
  cv::Mat texture;             // the portrait picture
  cv::Mat matte;               // CV_32F in [0, 1], the portrait's size (after the warp)
  double person_fraction = 0;  // of the picture the matte covers
  // The frontal render's area against the face mesh's at the same camera.
  double coverage_ratio = 0;
  // Colour step across the face/rest seam (mean gradient magnitude of the texture on it) and
  // the texture's own nearby (a band either side), in 8-bit levels per pixel.
  double seam_step = 0, nearby_step = 0;
  // Largest depth jump between neighbouring vertices (grid_step apart, portrait pixels) on the
  // seam, inside the face, and in the rest.
  double seam_depth_step = 0, face_depth_step = 0, rest_depth_step = 0;
  // How far inside the region's edge the grid left the outline's vertices before they were
  // moved onto it (mean, portrait pixels).
  double outline_offset_px = 0;
  double matte_seconds = 0, mesh_seconds = 0;
  double size_m = 0;  // the bust's larger side in model.glb's scale (the face 0.2 m)
};

// Throws p3d::Error: kInvalidArgument when the portrait has no warp map (the baseline) or the
// matte finds no person of min_person, kAssetMissing without the matte model.
BustResult build_bust(const PortraitResult& portrait, const geometry::GeometryResult& geo,
                      const BustOptions& options = {});

// The record of result.json: sizes, measures and seconds.
nlohmann::json bust_summary(const BustResult& bust);

}  // namespace p3d::portrait
