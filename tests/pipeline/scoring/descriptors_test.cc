#include "pipeline/scoring/descriptors.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/render/camera.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

namespace p3d::scoring {
namespace {

namespace fs = std::filesystem;

const bool kAssets = [] {
  setenv("PORTRAIT3D_ASSETS_DIR", P3D_SOURCE_DIR "/assets", 0);
  return true;
}();

// A skin-coloured image whose brightness follows `pattern`.
template <typename Pattern>
cv::Mat patterned(Pattern pattern) {
  cv::Mat image(256, 256, CV_8UC3);
  for (int y = 0; y < image.rows; ++y) {
    for (int x = 0; x < image.cols; ++x) {
      const double v = 40 * pattern(x, y);
      image.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<uint8_t>(110 + v), cv::saturate_cast<uint8_t>(140 + v),
                    cv::saturate_cast<uint8_t>(190 + 0.8 * v));
    }
  }
  return image;
}

// Warmer and less blue: the same picture painted with another palette.
cv::Mat recoloured(const cv::Mat& image) {
  cv::Mat out;
  cv::transform(image, out, cv::Matx34f(0.85f, 0, 0, 0, 0, 0.95f, 0, 5, 0, 0, 1.0f, 15));
  return out;
}

cv::Mat ellipse_mask(cv::Size size) {
  cv::Mat mask = cv::Mat::zeros(size, CV_8U);
  cv::ellipse(mask, {size.width / 2, size.height / 2}, {size.width * 2 / 5, size.height * 9 / 20},
              0, 0, 360, cv::Scalar(1), cv::FILLED);
  return mask;
}

void expect_recolour_closer(const cv::Mat& a, const cv::Mat& a_mask, const cv::Mat& b,
                            const cv::Mat& b_mask) {
  const std::vector<float> da = style_descriptor(a, a_mask);
  const std::vector<float> da2 = style_descriptor(recoloured(a), a_mask);
  const std::vector<float> db = style_descriptor(b, b_mask);
  ASSERT_EQ(da.size(), db.size());
  EXPECT_DOUBLE_EQ(style_similarity(da, da), 0.0);
  EXPECT_LT(style_similarity(da, da2), 0.0);                       // the recolouring is seen...
  EXPECT_GT(style_similarity(da, da2), style_similarity(da, db));  // ...but is the lesser change
  EXPECT_GT(style_similarity(da2, da), style_similarity(da2, db));
}

TEST(StyleDescriptor, RecolouredCopyIsCloserThanAnotherPattern) {
  const cv::Mat stripes = patterned([](int x, int y) { return std::sin(x / 3.0 + y / 7.0); });
  const cv::Mat blobs =
      patterned([](int x, int y) { return std::sin(x / 25.0) * std::cos(y / 31.0); });
  const cv::Mat mask = ellipse_mask(stripes.size());
  expect_recolour_closer(stripes, mask, blobs, mask);
  expect_recolour_closer(blobs, mask, stripes, mask);
}

TEST(StyleDescriptor, RecolouredFaceIsCloserThanAnotherFace) {
  const fs::path photos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";
  if (!fs::exists(photos / "grace_hopper.jpg") || !fs::exists(photos / "astronaut.png")) {
    GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  }
  auto region = [&](const char* name) {
    const cv::Mat image = core::read_image_file(photos / name, name);
    const face::FaceResult face = face::FaceAnalyzer::shared()->analyze(image);
    return texture::style_face_region(image, face.face.landmarks68, 256);
  };
  const texture::StyleRegion grace = region("grace_hopper.jpg");
  const texture::StyleRegion astronaut = region("astronaut.png");
  expect_recolour_closer(grace.image, grace.mask, astronaut.image, astronaut.mask);
  expect_recolour_closer(astronaut.image, astronaut.mask, grace.image, grace.mask);
}

TEST(StyleDescriptor, RejectsBadInput) {
  const cv::Mat image(64, 64, CV_8UC3, cv::Scalar::all(100));
  EXPECT_THROW(style_descriptor(image, cv::Mat::zeros(64, 64, CV_8U)), Error);  // empty region
  EXPECT_THROW(style_descriptor(image, cv::Mat::ones(32, 64, CV_8U)), Error);
  EXPECT_THROW(style_descriptor(cv::Mat(64, 64, CV_8UC1), cv::Mat::ones(64, 64, CV_8U)), Error);
}

TEST(Score, ARenderAgainstItsOwnDescriptorsIsPerfectAndARecolouringIsNot) {
  const cv::Mat image = patterned([](int x, int y) { return std::sin(x / 3.0 + y / 7.0); });
  cv::Mat coverage;
  ellipse_mask(image.size()).convertTo(coverage, CV_32F);
  const RenderDescriptors own = describe_render(image, coverage);
  const Scores same = score(own, own.identity, own.style);
  EXPECT_NEAR(same.identity_cosine, 1.0, 1e-6);
  EXPECT_DOUBLE_EQ(same.style_distance, 0.0);
  const RenderDescriptors other = describe_render(recoloured(image), coverage);
  const Scores recoloured_scores = score(other, own.identity, own.style);
  EXPECT_GT(recoloured_scores.style_distance, 0.0);
  EXPECT_DOUBLE_EQ(recoloured_scores.style_distance, -style_similarity(other.style, own.style));
  EXPECT_LT(recoloured_scores.identity_cosine, 1.0 - 1e-6);
  // Pixels covered less than half are not the face: none left is an error, not a score.
  EXPECT_THROW(describe_render(image, cv::Mat(image.size(), CV_32F, cv::Scalar(0.4))), Error);
}

TEST(CosineSimilarity, AngleOnlyAndZeroForZero) {
  EXPECT_NEAR(cosine_similarity({1, 0}, {3, 3}), std::sqrt(0.5), 1e-12);
  EXPECT_NEAR(cosine_similarity({1, 2, 3}, {2, 4, 6}), 1.0, 1e-12);
  EXPECT_NEAR(cosine_similarity({1, 2}, {-1, -2}), -1.0, 1e-12);
  EXPECT_EQ(cosine_similarity({0, 0}, {1, 2}), 0.0);
  EXPECT_THROW(cosine_similarity({1}, {1, 2}), Error);
}

// A square of two triangles in the photo's frame, (x0, y0) to (x1, y1), facing the camera.
render::Mesh square_mesh(double x0, double y0, double x1, double y1) {
  render::Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << x0, y0, 0, x1, y0, 0, x1, y1, 0, x0, y1, 0;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 2, 1, 0, 3, 2;
  mesh.uv.resize(4, 2);
  mesh.uv << 0, 0, 1, 0, 1, 1, 0, 1;
  return mesh;
}

TEST(FrontalPhotoFace, FramesThePhotoAsTheFrontalCameraFramesTheMesh) {
  // A photo whose colour encodes the position, so a misplaced crop shows.
  cv::Mat photo(480, 640, CV_8UC3);
  for (int y = 0; y < photo.rows; ++y) {
    for (int x = 0; x < photo.cols; ++x) photo.at<cv::Vec3b>(y, x) = cv::Vec3b(x / 3, y / 2, 60);
  }
  const render::Mesh mesh = square_mesh(200, 100, 500, 400);
  for (const int size : {64, 1024}) {  // shrinking by area, and enlarging
    SCOPED_TRACE(size);
    const cv::Mat face = frontal_photo_face(photo, mesh, size);
    ASSERT_EQ(face.size(), cv::Size(size, size));
    const render::Camera camera = render::orbit_camera(mesh, 0, 0, size, size);
    for (const double fx : {0.2, 0.5, 0.8}) {
      for (const double fy : {0.3, 0.6}) {
        const double x = 200 + fx * 300, y = 100 + fy * 300;
        const int i = cvRound(camera.scale * (x - camera.pivot.x()) + camera.offset.x());
        const int j = cvRound(camera.scale * (y - camera.pivot.y()) + camera.offset.y());
        const cv::Vec3b p = face.at<cv::Vec3b>(j, i);
        EXPECT_NEAR(p[0], x / 3, 2.5) << i << "," << j;
        EXPECT_NEAR(p[1], y / 2, 2.5) << i << "," << j;
      }
    }
    // Outside the mesh (the 5% margin) the crop is white, as renders are.
    EXPECT_EQ(face.at<cv::Vec3b>(1, 1), cv::Vec3b(255, 255, 255));
    EXPECT_EQ(face.at<cv::Vec3b>(size - 2, size / 2), cv::Vec3b(255, 255, 255));
  }
}

}  // namespace
}  // namespace p3d::scoring
