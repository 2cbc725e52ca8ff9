// The photo warp: control points land where they moved to, the border stays, and a warp that
// would fold is weakened until it does not.

#include "pipeline/portrait/photo_warp.h"

#include <gtest/gtest.h>

#include <cmath>

#include "proto/error.h"

namespace p3d::portrait {
namespace {

// A smooth test picture: every pixel different, so a shifted map shows.
cv::Mat gradient_image(int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      image.at<cv::Vec3b>(y, x) = {static_cast<uint8_t>(x * 255 / width),
                                   static_cast<uint8_t>(y * 255 / height), 128};
    }
  }
  return image;
}

// Points on a circle about (cx, cy).
std::vector<cv::Point2d> circle(double cx, double cy, double radius, int count) {
  std::vector<cv::Point2d> points;
  for (int i = 0; i < count; ++i) {
    const double a = 2 * M_PI * i / count;
    points.emplace_back(cx + radius * std::cos(a), cy + radius * std::sin(a));
  }
  return points;
}

TEST(PhotoWarp, UnmovedPointsLeaveThePhotoAsItIs) {
  const cv::Mat photo = gradient_image(160, 120);
  const std::vector<cv::Point2d> points = circle(80, 60, 30, 24);
  const PhotoWarp warp = warp_photo(photo, points, points);
  EXPECT_DOUBLE_EQ(warp.strength, 1.0);
  EXPECT_LT(warp.max_shift_px, 1e-3);
  EXPECT_LE(cv::norm(warp.image, photo, cv::NORM_INF), 1.0);
  EXPECT_EQ(warp.control_points, 24 + 4 * 12);
}

TEST(PhotoWarp, MovedPointsShowWhatWasUnderThemAndTheBorderStays) {
  const cv::Mat photo = gradient_image(200, 160);
  // A face outline widened by 12 px: each point of the wider circle shows the narrower one's.
  const std::vector<cv::Point2d> from = circle(100, 80, 30, 32), to = circle(100, 80, 42, 32);
  const PhotoWarp warp = warp_photo(photo, from, to);
  EXPECT_DOUBLE_EQ(warp.strength, 1.0);
  EXPECT_GE(warp.min_jacobian, 0.25);
  EXPECT_NEAR(warp.max_shift_px, 12.0, 2.0);
  for (size_t i = 0; i < to.size(); ++i) {
    const cv::Vec2f m = warp.map.at<cv::Vec2f>(cvRound(to[i].y), cvRound(to[i].x));
    // Within the grid's interpolation and the rounding of `to` to a pixel.
    EXPECT_NEAR(m[0], from[i].x + (cvRound(to[i].x) - to[i].x), 1.0) << i;
    EXPECT_NEAR(m[1], from[i].y + (cvRound(to[i].y) - to[i].y), 1.0) << i;
  }
  for (const cv::Point p :
       {cv::Point(0, 0), cv::Point(199, 0), cv::Point(100, 159), cv::Point(0, 80)}) {
    const cv::Vec2f m = warp.map.at<cv::Vec2f>(p);
    EXPECT_NEAR(m[0], p.x, 0.5) << p;
    EXPECT_NEAR(m[1], p.y, 0.5) << p;
  }
  // The centre is magnified, not moved.
  const cv::Vec2f centre = warp.map.at<cv::Vec2f>(80, 100);
  EXPECT_NEAR(centre[0], 100, 1.0);
  EXPECT_NEAR(centre[1], 80, 1.0);
}

TEST(PhotoWarp, AWarpThatWouldFoldIsWeakenedUntilItDoesNot) {
  const cv::Mat photo = gradient_image(200, 160);
  // Two neighbouring points swap places across 30 px: the full map turns over between them.
  const std::vector<cv::Point2d> from = {{85, 80}, {115, 80}, {100, 50}, {100, 110}};
  const std::vector<cv::Point2d> to = {{115, 80}, {85, 80}, {100, 50}, {100, 110}};
  const PhotoWarp warp = warp_photo(photo, from, to);
  EXPECT_LT(warp.strength, 1.0);
  EXPECT_GE(warp.min_jacobian, 0.25);
  // Where something else covers the picture (the head drawn in), the fold is not seen.
  cv::Mat hidden = cv::Mat::zeros(photo.size(), CV_8U);
  hidden(cv::Rect(60, 30, 80, 100)).setTo(1);
  const PhotoWarp covered = warp_photo(photo, from, to, hidden);
  EXPECT_GT(covered.strength, warp.strength);
  EXPECT_GE(covered.min_jacobian, 0.25);
}

TEST(PhotoWarp, RejectsWhatItCannotWarp) {
  const cv::Mat photo = gradient_image(64, 64);
  const std::vector<cv::Point2d> two = {{20, 20}, {40, 40}};
  const std::vector<cv::Point2d> outside = {{-5, 20}, {300, 20}, {20, -9}, {20, 900}};
  for (const auto& [image, from, to] :
       {std::tuple{cv::Mat(), two, two}, std::tuple{photo, two, two},
        std::tuple{photo, outside, outside},
        std::tuple{photo, circle(32, 32, 10, 8), circle(32, 32, 10, 7)}}) {
    try {
      warp_photo(image, from, to);
      ADD_FAILURE() << "no error for " << from.size() << " -> " << to.size() << " points";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << e.what();
    }
  }
}

}  // namespace
}  // namespace p3d::portrait
