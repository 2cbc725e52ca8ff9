#pragma once
// The likeness floor (issue 21): a stylized texture whose frontal render keeps less than a
// share of the photo texture's identity (faceres cosine against the content photo, as
// result.json and `portrait3d eval` score it) gets the photo texture blended back in, first
// where identity lives (brows, eyes, nose, mouth: geometry::feature_mask, feathered), then, if
// that is not enough, over the rest of the face; the least blend that meets the floor is kept.
// The loss's identity term sees blurred luminance (identity_term.h) and cannot restore what
// faceres charges the style's colour for; this step guarantees the floor, at the cost of style
// on the pairs that need it only.

#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"

namespace p3d::pipeline {

struct LikenessFloorReport {
  double floor = 0;          // asked for; 0 = off
  double photo_cosine = 0;   // identity cosine of the photo texture's frontal render
  double cosine_before = 0;  // ... of the stylized texture's
  double cosine_after = 0;   // ... of the texture returned
  double blend = 0;          // 0 = untouched; 1 = features from the photo; 2 = the photo texture
  int evaluations = 0;       // renders scored
  double seconds = 0;
};
nlohmann::json likeness_floor_json(const LikenessFloorReport& report);

struct KeptLikeness {
  cv::Mat texture;  // CV_8UC3 BGR
  LikenessFloorReport report;
};

// mesh: the result mesh (its first 468 UVs the face-mesh layout); stylized and photo_texture:
// CV_8UC3 BGR textures of the same size; content_identity: scoring::content_identity of the
// photo. floor in [0, 1]; 0 returns the stylized texture untouched (nothing rendered).
// Throws p3d::Error(kInvalidArgument) for mismatched textures or a floor out of range.
KeptLikeness keep_likeness(const render::Mesh& mesh, const cv::Mat& stylized,
                           const cv::Mat& photo_texture, const std::vector<float>& content_identity,
                           double floor);

}  // namespace p3d::pipeline
