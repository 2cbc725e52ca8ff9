#include "pipeline/geometry/rim_fill.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

namespace p3d::geometry {
namespace {

cv::Mat to_lab(const cv::Mat& bgr) {
  cv::Mat unit, lab;
  bgr.convertTo(unit, CV_32FC3, 1.0 / 255.0);
  cv::cvtColor(unit, lab, cv::COLOR_BGR2Lab);
  return lab;
}

float median_of(std::vector<float>& values) {
  const auto middle = values.begin() + values.size() / 2;
  std::nth_element(values.begin(), middle, values.end());
  return *middle;
}

// Below these spreads (Lab units) a very even skin would call every shading step non-skin.
constexpr float kMinSpread[3] = {6.0f, 3.0f, 3.0f};

// The skin model of the known texels (weight > 0) of `lab` between depths lo and hi.
SkinModel fit_skin(const cv::Mat& lab, const cv::Mat& weight, const cv::Mat& depth, double lo,
                   double hi) {
  std::vector<float> channel[3];
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      const float d = depth.at<float>(y, x);
      if (weight.at<float>(y, x) <= 0 || d < lo || d > hi) continue;
      const cv::Vec3f c = lab.at<cv::Vec3f>(y, x);
      for (int k = 0; k < 3; ++k) channel[k].push_back(c[k]);
    }
  }
  SkinModel skin;
  if (channel[0].size() < 64) return skin;  // too little of the face seen to tell its skin
  for (int k = 0; k < 3; ++k) {
    skin.median[k] = median_of(channel[k]);
    for (float& v : channel[k]) v = std::abs(v - skin.median[k]);
    skin.spread[k] = std::max(kMinSpread[k], 1.4826f * median_of(channel[k]));
  }
  skin.valid = true;
  return skin;
}

// Robust distance of each texel's Lab colour from the skin model (CV_32F).
cv::Mat skin_distance(const cv::Mat& lab, const SkinModel& skin) {
  cv::Mat distance(lab.size(), CV_32F);
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      const cv::Vec3f c = lab.at<cv::Vec3f>(y, x);
      float sum = 0;
      for (int k = 0; k < 3; ++k) {
        const float z = (c[k] - skin.median[k]) / skin.spread[k];
        sum += z * z;
      }
      distance.at<float>(y, x) = std::sqrt(sum);
    }
  }
  return distance;
}

}  // namespace

cv::Mat rim_depth(const cv::Mat& covered) {
  CV_Assert(covered.type() == CV_8U);
  cv::Mat inside = covered != 0;
  // The chart's edge is where covered texels meet uncovered ones, the image border included.
  cv::Mat padded;
  cv::copyMakeBorder(inside, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat distance;
  cv::distanceTransform(padded, distance, cv::DIST_L2, cv::DIST_MASK_PRECISE);
  distance = distance(cv::Rect(1, 1, covered.cols, covered.rows)).clone();
  std::vector<cv::Point> points;
  cv::findNonZero(inside, points);
  const double width = points.empty() ? 1.0 : std::max(1, cv::boundingRect(points).width);
  cv::Mat depth = distance / width;
  depth.setTo(-1.0f, ~inside);
  return depth;
}

cv::Mat feature_mask(const Eigen::MatrixX2d& face_mesh_uv, int size) {
  // Brow ends and tops, eye corners, nose tip, mouth corners and the lower lip's foot.
  static constexpr int kFeaturePoints[] = {46,  53,  52,  65,  55,  70,  63,  105, 66,  107,
                                           276, 283, 282, 295, 285, 300, 293, 334, 296, 336,
                                           33,  133, 362, 263, 1,   4,   61,  291, 17};
  std::vector<cv::Point> points;
  for (const int i : kFeaturePoints) {
    if (i >= face_mesh_uv.rows()) continue;
    points.emplace_back(int(std::lround(face_mesh_uv(i, 0) * size)),
                        int(std::lround(face_mesh_uv(i, 1) * size)));
  }
  cv::Mat mask(size, size, CV_8U, cv::Scalar(0));
  if (points.size() < 3) return mask;
  std::vector<cv::Point> hull;
  cv::convexHull(points, hull);
  cv::fillConvexPoly(mask, hull, cv::Scalar(255));
  const int margin = std::max(1, int(std::lround(0.02 * size)));
  cv::dilate(mask, mask,
             cv::getStructuringElement(cv::MORPH_ELLIPSE, {2 * margin + 1, 2 * margin + 1}));
  return mask;
}

RimReport drop_non_skin_rim(const cv::Mat& colour, cv::Mat& weight, const cv::Mat& depth,
                            const cv::Mat& protect, const RimOptions& options) {
  RimReport report;
  // The skin is learnt inside the reach of the rim's hair, from cheeks, forehead and jaw; eyes,
  // brows, nostrils and lips lie there too but, a minority, barely move the median.
  const cv::Mat lab = to_lab(colour);
  report.skin = fit_skin(lab, weight, depth, options.reach, 2.5 * options.reach);
  if (!report.skin.valid) return report;
  const cv::Mat distance = skin_distance(lab, report.skin);
  // Non-skin (or unseen) texels within reach; of them, those joined to the chart's edge are
  // hair, ears or background reaching in, while the brows and eyes stand apart.
  cv::Mat candidate(weight.size(), CV_8U, cv::Scalar(0));
  int known = 0, non_skin = 0;
  for (int y = 0; y < weight.rows; ++y) {
    for (int x = 0; x < weight.cols; ++x) {
      const float d = depth.at<float>(y, x);
      if (d < 0 || d > options.reach) continue;
      const bool seen = weight.at<float>(y, x) > 0;
      const bool skin = seen && distance.at<float>(y, x) <= options.tolerance;
      if (seen && d < options.measure_band) {
        ++known;
        non_skin += !skin;
      }
      const bool kept = !protect.empty() && protect.at<uint8_t>(y, x);
      candidate.at<uint8_t>(y, x) = skin || kept ? 0 : 255;
    }
  }
  report.non_skin_before = known ? double(non_skin) / known : 0.0;
  cv::Mat labels;
  const int n = cv::connectedComponents(candidate, labels, 8, CV_32S);
  std::vector<uint8_t> at_edge(n, 0);
  for (int y = 0; y < labels.rows; ++y) {
    for (int x = 0; x < labels.cols; ++x) {
      const int label = labels.at<int>(y, x);
      if (label > 0 && depth.at<float>(y, x) < options.edge) at_edge[label] = 1;
    }
  }
  for (int y = 0; y < labels.rows; ++y) {
    for (int x = 0; x < labels.cols; ++x) {
      float& w = weight.at<float>(y, x);
      if (w > 0 && at_edge[labels.at<int>(y, x)]) {
        w = 0;
        ++report.dropped;
      }
    }
  }
  return report;
}

double non_skin_fraction(const cv::Mat& texture, const cv::Mat& depth, const SkinModel& skin,
                         const RimOptions& options) {
  if (!skin.valid) return 0;
  const cv::Mat distance = skin_distance(to_lab(texture), skin);
  int band = 0, non_skin = 0;
  for (int y = 0; y < depth.rows; ++y) {
    for (int x = 0; x < depth.cols; ++x) {
      const float d = depth.at<float>(y, x);
      if (d < 0 || d >= options.measure_band) continue;
      ++band;
      non_skin += distance.at<float>(y, x) > options.tolerance;
    }
  }
  return band ? double(non_skin) / band : 0.0;
}

}  // namespace p3d::geometry
