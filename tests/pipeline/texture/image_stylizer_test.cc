// Whole-image STROTSS on tiny pictures with the default network: the picture keeps its size,
// takes the artwork's colours, follows its guide where the mask says, and is deterministic.

#include "pipeline/texture/image_stylizer.h"

#include <gtest/gtest.h>

#include <cstdlib>

#include "proto/error.h"

namespace p3d::texture {
namespace {

const bool kAssets = [] {
  setenv("PORTRAIT3D_ASSETS_DIR", P3D_SOURCE_DIR "/assets", 0);
  return true;
}();

// A bluish picture with stripes (not square: the canvas and the view must keep its shape).
cv::Mat bluish(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const int stripe = (x / 6) % 2 ? 30 : 0;
      image.at<cv::Vec3b>(y, x) = {static_cast<uint8_t>(170 + stripe), 110, 70};
    }
  }
  return image;
}

// A red artwork with dark dabs.
cv::Mat reddish() {
  cv::Mat image(72, 72, CV_8UC3, cv::Scalar(40, 50, 210));
  for (int y = 4; y < 72; y += 12) {
    for (int x = 4; x < 72; x += 12) image(cv::Rect(x, y, 4, 4)).setTo(cv::Scalar(20, 20, 60));
  }
  return image;
}

ImageStyleOptions tiny() {
  ImageStyleOptions o;
  o.iterations = 30;
  o.view_size = 64;
  o.samples = 256;
  o.style_samples = 256;
  o.learning_rate = 0.03;
  return o;
}

TEST(ImageStylizer, TakesTheArtworksColoursAndKeepsThePicturesSize) {
  const cv::Mat content = bluish(120, 80);
  int calls = 0;
  const ImageStyleResult r = stylize_image(
      content, reddish(), {}, {}, tiny(), [&](int, int) { ++calls; }, nullptr);
  EXPECT_EQ(calls, 30);
  ASSERT_EQ(r.image.size(), content.size());
  ASSERT_EQ(r.image.type(), CV_8UC3);
  const cv::Scalar before = cv::mean(content), after = cv::mean(r.image);
  EXPECT_GT(after[2] - before[2], 20) << after;   // red up
  EXPECT_LT(after[0] - before[0], -20) << after;  // blue down
  EXPECT_EQ(r.feature_net, resolve_feature_net(""));
  EXPECT_GE(r.detail_levels, 0);
}

TEST(ImageStylizer, TheGuideHoldsItsRegion) {
  const cv::Mat content = bluish(120, 80);
  const cv::Mat guide(content.size(), CV_8UC3, cv::Scalar(60, 200, 60));  // green
  cv::Mat mask = cv::Mat::zeros(content.size(), CV_32F);
  mask(cv::Rect(0, 0, 60, 80)).setTo(1.0f);
  ImageStyleOptions o = tiny();
  const ImageStyleResult plain = stylize_image(content, reddish(), {}, {}, o, {}, nullptr);
  o.guide_weight = 10;
  const ImageStyleResult guided = stylize_image(content, reddish(), guide, mask, o, {}, nullptr);
  const cv::Rect left(4, 4, 50, 72);
  EXPECT_GT(cv::mean(guided.image(left))[1] - cv::mean(plain.image(left))[1], 15);
  // A guide of another size is refused.
  try {
    stylize_image(content, reddish(), guide(cv::Rect(0, 0, 40, 40)), mask, o, {}, nullptr);
    ADD_FAILURE() << "a guide of another size passed";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  }
}

TEST(ImageStylizer, AFixedSeedGivesTheSamePicture) {
  ImageStyleOptions o = tiny();
  o.iterations = 5;
  o.seed = 3;
  const cv::Mat content = bluish(64, 96);
  const cv::Mat a = stylize_image(content, reddish(), {}, {}, o, {}, nullptr).image;
  const cv::Mat b = stylize_image(content, reddish(), {}, {}, o, {}, nullptr).image;
  EXPECT_EQ(cv::norm(a, b, cv::NORM_INF), 0.0);
}

}  // namespace
}  // namespace p3d::texture
