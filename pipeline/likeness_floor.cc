#include "pipeline/likeness_floor.h"

#include <algorithm>
#include <chrono>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/timing.h"
#include "pipeline/geometry/face_topology.h"
#include "pipeline/geometry/rim_fill.h"
#include "pipeline/result_views.h"
#include "pipeline/scoring/descriptors.h"
#include "proto/error.h"

namespace p3d::pipeline {
namespace {

// The blend's scan step over [0, 2], and the bisection steps that refine the first step that
// meets the floor: the blend is found to kScanStep / 2^kRefineSteps.
constexpr double kScanStep = 0.125;
constexpr int kRefineSteps = 3;
// The feature region's feathering, Gaussian sigma over the texture's side.
constexpr double kFeather = 0.03;

}  // namespace

nlohmann::json likeness_floor_json(const LikenessFloorReport& r) {
  return {{"floor", r.floor},
          {"photo_identity_cosine", r.photo_cosine},
          {"identity_cosine_before", r.cosine_before},
          {"identity_cosine_after", r.cosine_after},
          {"blend", r.blend},
          {"evaluations", r.evaluations},
          {"seconds", r.seconds}};
}

KeptLikeness keep_likeness(const render::Mesh& mesh, const cv::Mat& stylized,
                           const cv::Mat& photo_texture, const std::vector<float>& content_identity,
                           double floor) {
  if (!(floor >= 0 && floor <= 1)) {
    throw Error(ErrorCode::kInvalidArgument, "likeness_floor: must be in [0, 1]");
  }
  if (stylized.type() != CV_8UC3 || photo_texture.type() != CV_8UC3 ||
      stylized.size() != photo_texture.size() || stylized.rows != stylized.cols ||
      mesh.uv.rows() < geometry::kFaceMeshPoints) {
    throw Error(ErrorCode::kInvalidArgument, "likeness_floor: mismatched textures or mesh");
  }
  const auto start = std::chrono::steady_clock::now();
  KeptLikeness kept{stylized, {}};
  LikenessFloorReport& report = kept.report;
  report.floor = floor;
  const auto cosine = [&](const cv::Mat& texture) {
    ++report.evaluations;
    const ResultView frontal =
        render_result_view(mesh, texture, "frontal", 0, 0, scoring::kScoreSize);
    return scoring::cosine_similarity(scoring::render_identity(frontal.image), content_identity);
  };
  const auto done = [&] {
    report.seconds = core::seconds_since(start);
    return kept;
  };
  if (floor == 0) return done();
  report.photo_cosine = cosine(photo_texture);
  report.cosine_before = report.cosine_after = cosine(stylized);
  const double target = floor * report.photo_cosine;
  if (report.photo_cosine <= 0 || report.cosine_before >= target) return done();

  const int size = stylized.rows;
  cv::Mat features;
  geometry::feature_mask(mesh.uv.topRows(geometry::kFaceMeshPoints), size)
      .convertTo(features, CV_32F, 1.0 / 255);
  cv::GaussianBlur(features, features, cv::Size(), kFeather * size);
  cv::Mat from, to;
  stylized.convertTo(from, CV_32FC3);
  photo_texture.convertTo(to, CV_32FC3);
  const cv::Mat difference = to - from;
  // blend b: the features take min(b, 1) of the photo, the rest max(b - 1, 0); at b = 2 the
  // texture is the photo texture, whose cosine meets any floor up to 1.
  const auto blended = [&](double b) {
    const cv::Mat share = std::min(b, 1.0) * features + std::max(b - 1.0, 0.0) * (1 - features);
    cv::Mat share3, out;
    cv::merge(std::vector<cv::Mat>(3, share), share3);
    cv::Mat(from + difference.mul(share3)).convertTo(out, CV_8UC3);
    return out;
  };
  // The cosine does not grow monotonically with the blend (a little of the photo can meet
  // the floor where all of its features do not), so the blend is scanned upwards from 0 and
  // the first step that meets the floor is refined by bisection: the least blend found.
  // Until a blend meets it: b = 2, the photo texture.
  kept.texture = photo_texture;
  report.blend = 2;
  report.cosine_after = report.photo_cosine;
  const auto meets = [&](double b) {
    cv::Mat texture = blended(b);
    const double c = cosine(texture);
    if (c < target) return false;
    kept.texture = texture;
    report.blend = b;
    report.cosine_after = c;
    return true;
  };
  double fails = 0;
  for (double b = kScanStep; b < 2 && !meets(b); b += kScanStep) fails = b;
  for (int step = 0; step < kRefineSteps; ++step) {
    const double b = 0.5 * (fails + report.blend);
    if (!meets(b)) fails = b;
  }
  return done();
}

}  // namespace p3d::pipeline
