#pragma once
// The mask's rim: along the edge of the face-mesh chart the photo often shows hair, ears or
// background instead of skin (the mesh's outline never follows the face exactly), and the
// texture stage would paint them onto the cheek. The skin colour is estimated from the inside of
// the face; regions of non-skin colour that reach in from the chart's edge are dropped so that
// the canonical texture's fill takes them from the neighbouring skin.

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace p3d::geometry {

struct RimOptions {
  double reach = 0.18;         // of the chart's width: how deep non-skin may reach in from the edge
  double edge = 0.03;          // ... the band that counts as the edge
  double measure_band = 0.05;  // ... and the outer band the reported fractions are taken over
  double tolerance = 3.5;      // robust z-distance in Lab beyond which a colour is not skin
};

// Median and robust spread (1.4826 MAD, floored) of skin colour in CIE Lab, per channel.
struct SkinModel {
  cv::Vec3f median, spread;
  bool valid = false;
};

// Where a chart texel lies: its distance from the chart's edge over the chart's width (0 at
// the edge); -1 outside the chart. `covered` is CV_8U, non-zero inside.
cv::Mat rim_depth(const cv::Mat& covered);

struct RimReport {
  int dropped = 0;             // texels set to weight 0
  double non_skin_before = 0;  // share of the measure band's known texels that are not skin
  double non_skin_after = -1;  // ... of its texels in the filled texture (set by the caller)
  SkinModel skin;
};

// The texels of the face's features (brows, eyes, nose, mouth: the hull of their face-mesh
// points, widened a little) in a chart of side `size`, from the face-mesh points' texture
// coordinates (kFaceMeshPoints x 2; the layout is fixed, so this is too). CV_8U, 255 inside.
cv::Mat feature_mask(const Eigen::MatrixX2d& face_mesh_uv, int size);

// Sets weight 0 on the non-skin texels joined to the chart's edge, outside `protect` (CV_8U,
// non-zero: kept; empty: none); `depth` from rim_depth.
RimReport drop_non_skin_rim(const cv::Mat& colour, cv::Mat& weight, const cv::Mat& depth,
                            const cv::Mat& protect, const RimOptions& options = {});

// Share of the measure band's chart texels of `texture` (CV_8UC3 BGR) that are not skin.
double non_skin_fraction(const cv::Mat& texture, const cv::Mat& depth, const SkinModel& skin,
                         const RimOptions& options = {});

}  // namespace p3d::geometry
