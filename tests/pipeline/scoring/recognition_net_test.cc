// The second face recogniser (face-api's port of dlib's ResNet): real faces from the test
// photos, framed as the scores frame them. Its parity with face-api is tests/node's.

#include "pipeline/scoring/recognition_net.h"

#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/scoring/descriptors.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

namespace p3d::scoring {
namespace {

namespace fs = std::filesystem;

TEST(RecognitionNet, TellsTheSamePersonFromAnother) {
  setenv("PORTRAIT3D_ASSETS_DIR", P3D_SOURCE_DIR "/assets", 0);
  const fs::path photos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";
  if (!fs::exists(photos / "grace_hopper.jpg") || !fs::exists(photos / "astronaut.png")) {
    GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  }
  auto face = [&](const char* name, double blur) {
    const cv::Mat image = core::read_image_file(photos / name, name);
    const face::FaceResult found = face::FaceAnalyzer::shared()->analyze(image);
    cv::Mat crop = texture::style_face_region(image, found.face.landmarks68, kScoreSize).image;
    if (blur > 0) cv::GaussianBlur(crop, crop, cv::Size(0, 0), blur);
    return crop;
  };
  const std::vector<float> grace = recognition_descriptor(face("grace_hopper.jpg", 0));
  ASSERT_EQ(grace.size(), 128u);
  const double same = cosine_similarity(grace, recognition_descriptor(face("grace_hopper.jpg", 2)));
  const double other = cosine_similarity(grace, recognition_descriptor(face("astronaut.png", 0)));
  EXPECT_GT(same, 0.9);
  EXPECT_LT(other, same - 0.05) << same << " vs " << other;
  EXPECT_THROW(recognition_descriptor(cv::Mat(10, 10, CV_8UC1)), Error);
}

}  // namespace
}  // namespace p3d::scoring
