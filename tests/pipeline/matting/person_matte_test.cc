// The person matte on real photos: the face and the hair above it are foreground, the backdrop
// above the shoulders is background. Where the face and hair are comes from the face detector.
// Its parity with @tensorflow/tfjs is tests/node/matte_parity.mjs's.

#include "pipeline/matting/person_matte.h"

#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "proto/error.h"

namespace p3d::matting {
namespace {

namespace fs = std::filesystem;

const fs::path kPhotos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";

cv::Mat photo(const std::string& name) {
  // The test runs from the build tree: point it at the assets set-up installed, unless told.
  setenv("PORTRAIT3D_ASSETS_DIR", P3D_SOURCE_DIR "/assets", 0);
  const fs::path path = kPhotos / name;
  if (!fs::exists(path)) return {};
  return core::read_image_file(path, name);
}

// The matte's mean over a 9 x 9 patch centred on (x, y).
double patch(const cv::Mat& alpha, double x, double y) {
  const cv::Rect box = cv::Rect(static_cast<int>(x) - 4, static_cast<int>(y) - 4, 9, 9) &
                       cv::Rect(0, 0, alpha.cols, alpha.rows);
  return cv::mean(alpha(box))[0];
}

void expect_valid_matte(const cv::Mat& alpha, const cv::Mat& image) {
  ASSERT_EQ(alpha.type(), CV_32F);
  ASSERT_EQ(alpha.size(), image.size());
  double lo = 0, hi = 0;
  cv::minMaxLoc(alpha, &lo, &hi);
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
}

TEST(PersonMatte, FaceAndHairAreForegroundTheBackdropBackground) {
  // grace_hopper: a flag and a blue backdrop behind her, her cap above the forehead;
  // astronaut: a flag and a shuttle model behind her, brown hair above the forehead.
  for (const char* name : {"grace_hopper.jpg", "astronaut.png"}) {
    SCOPED_TRACE(name);
    const cv::Mat image = photo(name);
    if (image.empty()) GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
    const cv::Mat alpha = person_matte(image);
    expect_valid_matte(alpha, image);

    const Landmarks68 points = face::FaceAnalyzer::shared()->analyze(image).face.landmarks68;
    const auto& brow_left = points[19];
    const auto& brow_right = points[24];
    const auto& nose = points[30];
    const auto& chin = points[8];
    EXPECT_GT(patch(alpha, nose[0], nose[1]), 0.5) << "face centre";
    // Above the brows by 60 % of the brow-to-chin height: the top of the head.
    const double brow_y = (brow_left[1] + brow_right[1]) / 2;
    const double top_y = brow_y - 0.6 * (chin[1] - brow_y);
    ASSERT_GT(top_y, 0);
    EXPECT_GT(patch(alpha, (brow_left[0] + brow_right[0]) / 2, top_y), 0.5) << "above the forehead";
    // The top corners are backdrop (the bottom ones are her shoulders).
    EXPECT_LT(patch(alpha, 4, 4), 0.5) << "top left";
    EXPECT_LT(patch(alpha, image.cols - 5, 4), 0.5) << "top right";
    // Most of the matte is decided: a segmentation, not a haze.
    cv::Mat soft;
    cv::inRange(alpha, 0.1, 0.9, soft);
    EXPECT_LT(cv::countNonZero(soft), 0.1 * alpha.total());
  }
}

TEST(PersonMatte, ImageSizedForWideAndLargePhotos) {
  const cv::Mat messi = photo("messi5.jpg");  // 548 x 342, a football pitch
  if (messi.empty()) GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  expect_valid_matte(person_matte(messi), messi);
  // Above 1024 px the network sees the photo shrunk; the matte still has the photo's size.
  cv::Mat large;
  cv::resize(photo("grace_hopper.jpg"), large, cv::Size(1100, 1289));
  const cv::Mat alpha = person_matte(large);
  expect_valid_matte(alpha, large);
  EXPECT_LT(patch(alpha, 10, 10), 0.5);
  EXPECT_GT(patch(alpha, 550, 700), 0.5);
}

TEST(PersonMatte, RejectsOtherImageTypes) {
  for (const cv::Mat& bad :
       {cv::Mat(), cv::Mat(64, 64, CV_8UC1, cv::Scalar(0)), cv::Mat(64, 64, CV_8UC4, cv::Scalar(0)),
        cv::Mat(64, 64, CV_32FC3, cv::Scalar(0))}) {
    try {
      person_matte(bad);
      ADD_FAILURE() << "accepted type " << bad.type();
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << e.what();
    }
  }
}

// The model loads on the first matte of a process, so this runs in a fresh one.
TEST(PersonMatteDeathTest, WithoutTheModelAnAssetError) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  const fs::path empty = fs::temp_directory_path() / "p3d_matte_no_assets";
  fs::create_directories(empty);
  EXPECT_EXIT(
      {
        setenv("PORTRAIT3D_ASSETS_DIR", empty.c_str(), 1);
        try {
          person_matte(cv::Mat(64, 64, CV_8UC3, cv::Scalar(0)));
        } catch (const Error& e) {
          std::exit(e.code() == ErrorCode::kAssetMissing ? 0 : 2);
        }
        std::exit(3);
      },
      testing::ExitedWithCode(0), "");
}

}  // namespace
}  // namespace p3d::matting
