#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/geometry/canonical_texture.h"
#include "pipeline/geometry/rim_fill.h"

namespace p3d::geometry {
namespace {

constexpr int kSize = 200;
const cv::Scalar kSkin(120, 150, 200);  // BGR
const cv::Scalar kHair(30, 35, 45);

// A round chart of skin with hair reaching in from its left edge and a brow-like dark bar
// within the hair's reach of the edge but clear of the hair.
struct Chart {
  cv::Mat covered, colour, weight, hair, brow;
};

Chart make_chart() {
  Chart c;
  c.covered = cv::Mat(kSize, kSize, CV_8U, cv::Scalar(0));
  cv::circle(c.covered, {kSize / 2, kSize / 2}, 90, cv::Scalar(1), cv::FILLED);
  cv::Mat skin(kSize, kSize, CV_8UC3, kSkin);
  cv::Mat noise(kSize, kSize, CV_8UC3);
  cv::randu(noise, cv::Scalar::all(0), cv::Scalar::all(12));  // skin is never quite even
  skin += noise;
  c.hair = cv::Mat(kSize, kSize, CV_8U, cv::Scalar(0));
  cv::rectangle(c.hair, cv::Rect(0, 60, 32, 50), cv::Scalar(255), cv::FILLED);
  c.hair &= c.covered * 255;
  c.brow = cv::Mat(kSize, kSize, CV_8U, cv::Scalar(0));
  cv::rectangle(c.brow, cv::Rect(45, 70, 30, 8), cv::Scalar(255), cv::FILLED);  // within reach
  skin.setTo(kHair, c.hair | c.brow);
  skin.convertTo(c.colour, CV_32FC3);
  c.covered.convertTo(c.weight, CV_32F);
  return c;
}

int dropped_in(const cv::Mat& before, const cv::Mat& after, const cv::Mat& region) {
  return cv::countNonZero((before > 0) & (after <= 0) & region);
}

TEST(RimFillTest, DepthRunsFromTheEdgeOverTheChartsWidth) {
  const Chart c = make_chart();
  const cv::Mat depth = rim_depth(c.covered);
  EXPECT_EQ(depth.at<float>(0, 0), -1.0f);  // outside
  EXPECT_NEAR(depth.at<float>(kSize / 2, 11), 0.0, 0.01);
  EXPECT_NEAR(depth.at<float>(kSize / 2, kSize / 2), 0.5, 0.02);
}

TEST(RimFillTest, HairJoinedToTheEdgeIsDroppedAndTheBrowIsKept) {
  const Chart c = make_chart();
  const cv::Mat depth = rim_depth(c.covered);
  cv::Mat weight = c.weight.clone();
  const RimReport r = drop_non_skin_rim(c.colour, weight, depth, cv::Mat());
  ASSERT_TRUE(r.skin.valid);
  const int hair = cv::countNonZero(c.hair & (depth >= 0) & (depth <= RimOptions{}.reach));
  EXPECT_GE(dropped_in(c.weight, weight, c.hair), hair * 95 / 100);
  EXPECT_EQ(dropped_in(c.weight, weight, c.brow), 0);
  const cv::Mat skin = (c.covered > 0) & ~c.hair & ~c.brow;
  EXPECT_LT(dropped_in(c.weight, weight, skin), cv::countNonZero(skin) / 200);
  EXPECT_GT(r.non_skin_before, 0.05);

  // Filled from the skin beside it, the rim is skin again.
  cv::Mat filled;
  pull_push_fill(c.colour, weight).convertTo(filled, CV_8UC3);
  cv::Mat unfilled;
  c.colour.convertTo(unfilled, CV_8UC3);
  EXPECT_GT(non_skin_fraction(unfilled, depth, r.skin), 0.05);
  EXPECT_LT(non_skin_fraction(filled, depth, r.skin), 0.01);
}

TEST(RimFillTest, FeaturesAreNeverDropped) {
  const Chart c = make_chart();
  const cv::Mat depth = rim_depth(c.covered);
  cv::Mat weight = c.weight.clone();
  drop_non_skin_rim(c.colour, weight, depth, c.hair);  // the hair region marked as a feature
  EXPECT_EQ(dropped_in(c.weight, weight, c.hair), 0);
}

TEST(RimFillTest, FeatureMaskCoversTheFaceMeshFeaturesOnly) {
  // Points on a circle of radius 0.3 around the chart's centre stand in for the features.
  Eigen::MatrixX2d uv = Eigen::MatrixX2d::Constant(468, 2, 0.5);
  for (int i = 0; i < 468; ++i) {
    uv(i, 0) = 0.5 + 0.3 * std::cos(i * 0.7);
    uv(i, 1) = 0.5 + 0.3 * std::sin(i * 0.7);
  }
  const cv::Mat mask = feature_mask(uv, kSize);
  EXPECT_EQ(mask.at<uint8_t>(kSize / 2, kSize / 2), 255);
  EXPECT_EQ(mask.at<uint8_t>(2, 2), 0);
  EXPECT_EQ(mask.at<uint8_t>(kSize / 2, 2), 0);
}

}  // namespace
}  // namespace p3d::geometry
