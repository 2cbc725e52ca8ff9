// The likeness floor on a real face at a small texture: a stylization that keeps the person is
// left alone, one that lost the features gets the photo's back until the floor is met, and the
// cosine it reports is the one the result is scored by.

#include "pipeline/likeness_floor.h"

#include <gtest/gtest.h>

#include <filesystem>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/geometry/face_topology.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/geometry/rim_fill.h"
#include "pipeline/result_views.h"
#include "pipeline/scoring/descriptors.h"
#include "proto/error.h"
#include "tests/support/test_assets.h"

namespace p3d::pipeline {
namespace {

namespace fs = std::filesystem;

const fs::path& kPhotos = test::kTestPhotos;

struct Inputs {
  geometry::GeometryResult geo;
  std::vector<float> identity;  // the content photo's
};

const Inputs& inputs() {
  static const Inputs in = [] {
    const cv::Mat photo = core::read_image_file(kPhotos / "grace_hopper.jpg", "content image");
    const cv::Mat style = core::read_image_file(kPhotos / "messi5.jpg", "style image");
    geometry::GeometryOptions options;
    options.texture_size = 256;
    Inputs i;
    i.geo = geometry::run_geometry(photo, style, options);
    i.identity = scoring::content_identity(photo, i.geo.content_mesh);
    return i;
  }();
  return in;
}

#define SKIP_WITHOUT_PHOTOS()                                                           \
  if (!fs::exists(kPhotos / "grace_hopper.jpg") || !fs::exists(kPhotos / "messi5.jpg")) \
  GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)"

double scored_cosine(const cv::Mat& texture) {
  const ResultView v =
      render_result_view(inputs().geo.mesh, texture, "frontal", 0, 0, scoring::kScoreSize);
  return scoring::cosine_similarity(scoring::render_identity(v.image), inputs().identity);
}

cv::Mat feature_region(int size) {
  return geometry::feature_mask(inputs().geo.mesh.uv.topRows(geometry::kFaceMeshPoints), size);
}

// The photo texture a little warmer everywhere (so that no texel is the photo's), with brows,
// eyes, nose and mouth painted over in one flat colour.
cv::Mat featureless(const cv::Mat& texture) {
  cv::Mat out = texture + cv::Scalar(0, 6, 12);
  out.setTo(cv::Scalar(120, 140, 170), feature_region(out.rows));
  return out;
}

TEST(LikenessFloor, LeavesAStylizationThatKeepsThePersonAlone) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  const KeptLikeness kept =
      keep_likeness(in.geo.mesh, in.geo.texture, in.geo.texture, in.identity, 0.9);
  EXPECT_EQ(kept.report.blend, 0);
  EXPECT_EQ(kept.report.evaluations, 2);
  EXPECT_DOUBLE_EQ(kept.report.cosine_before, kept.report.photo_cosine);
  EXPECT_EQ(cv::norm(kept.texture, in.geo.texture, cv::NORM_INF), 0);
}

TEST(LikenessFloor, BringsThePhotosFeaturesBackUntilTheFloorIsMet) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  const cv::Mat stylized = featureless(in.geo.texture);
  const double floor = 0.97;
  const KeptLikeness kept =
      keep_likeness(in.geo.mesh, stylized, in.geo.texture, in.identity, floor);
  const LikenessFloorReport& r = kept.report;
  ASSERT_LT(r.cosine_before, floor * r.photo_cosine) << "the painted-over features must cost";
  EXPECT_GE(r.cosine_after, floor * r.photo_cosine);
  EXPECT_GT(r.blend, 0);
  EXPECT_LE(r.blend, 2);
  // What it reports is what the result is scored by.
  EXPECT_NEAR(scored_cosine(kept.texture), r.cosine_after, 1e-9);
  EXPECT_NEAR(scored_cosine(stylized), r.cosine_before, 1e-9);
  // The features come back first. Painted-over features need no more than them (b <= 1), so
  // far from them (the chart's corner, outside the face) the stylized colour stays, while the
  // feature region moves to the photo's.
  ASSERT_LE(r.blend, 1);
  EXPECT_EQ(kept.texture.at<cv::Vec3b>(0, 0), stylized.at<cv::Vec3b>(0, 0));
  const cv::Mat region = feature_region(stylized.rows);
  EXPECT_LT(cv::norm(kept.texture, in.geo.texture, cv::NORM_L1, region),
            0.8 * cv::norm(stylized, in.geo.texture, cv::NORM_L1, region));
}

TEST(LikenessFloor, OffMeansUntouchedAndBadInputIsRefused) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  const cv::Mat stylized = featureless(in.geo.texture);
  const KeptLikeness off = keep_likeness(in.geo.mesh, stylized, in.geo.texture, in.identity, 0);
  EXPECT_EQ(off.report.evaluations, 0);
  EXPECT_EQ(cv::norm(off.texture, stylized, cv::NORM_INF), 0);
  EXPECT_THROW(keep_likeness(in.geo.mesh, stylized, in.geo.texture, in.identity, 1.5), Error);
  cv::Mat small;
  cv::resize(in.geo.texture, small, cv::Size(128, 128));
  EXPECT_THROW(keep_likeness(in.geo.mesh, stylized, small, in.identity, 0.9), Error);
}

}  // namespace
}  // namespace p3d::pipeline
