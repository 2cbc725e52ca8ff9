// The whole portrait on real photos at tiny sizes: the picture keeps the photo's framing, the
// stylized head is drawn in where the deformed face is, the shape reaches the picture, and the
// plain baseline has none of it.

#include "pipeline/portrait/portrait_stage.h"

#include "pipeline/portrait/portrait_bust.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/render/mesh.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"
#include "tests/support/test_assets.h"

namespace p3d::portrait {
namespace {

namespace fs = std::filesystem;

const fs::path& kPhotos = test::kTestPhotos;

PortraitOptions tiny_options() {
  PortraitOptions o;
  o.max_side = 256;
  o.style.iterations = 6;
  o.style.view_size = 96;
  o.style.samples = 128;
  o.style.style_samples = 128;
  return o;
}

struct Inputs {
  cv::Mat photo, style;
  geometry::GeometryResult geo;
};

// Grace Hopper after Messi with the shape change doubled, so that it shows at 256 px.
const Inputs& inputs() {
  static const Inputs in = [] {
    Inputs i;
    i.photo = core::read_image_file(kPhotos / "grace_hopper.jpg", "content image");
    i.style = core::read_image_file(kPhotos / "messi5.jpg", "style image");
    geometry::GeometryOptions options;
    options.texture_size = 256;
    options.scale = 2.0;
    i.geo = geometry::run_geometry(i.photo, i.style, options);
    return i;
  }();
  return in;
}

#define SKIP_WITHOUT_PHOTOS()                                                           \
  if (!fs::exists(kPhotos / "grace_hopper.jpg") || !fs::exists(kPhotos / "messi5.jpg")) \
  GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)"

TEST(PortraitStage, KeepsThePhotosFramingAndDrawsTheHeadWhereTheFaceIs) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  int calls = 0;
  const PortraitResult r = run_portrait(
      in.photo, in.style, in.geo, in.geo.texture, tiny_options(),
      [&](int, int total) {
        ++calls;
        EXPECT_EQ(total, 6);
      },
      nullptr);
  EXPECT_EQ(calls, 6);
  EXPECT_EQ(std::max(r.image.cols, r.image.rows), 256);
  EXPECT_NEAR(static_cast<double>(r.image.cols) / r.image.rows,
              static_cast<double>(in.photo.cols) / in.photo.rows, 0.01);
  EXPECT_EQ(r.start.size(), r.image.size());
  EXPECT_GE(r.warp.control_points, 3);
  EXPECT_GT(r.warp.strength, 0.0);
  EXPECT_GE(r.warp.min_jacobian, 0.25);
  EXPECT_GT(r.warp.max_shift_px, 1.0);
  // The guide covers the face (the landmarks' centre) and no corner.
  double cx = 0, cy = 0;
  for (const auto& p : r.target_landmarks) cx += p[0] / 68, cy += p[1] / 68;
  EXPECT_GT(r.face_mask.at<float>(cvRound(cy), cvRound(cx)), 0.9f);
  EXPECT_EQ(r.face_mask.at<float>(0, 0), 0.0f);
  EXPECT_EQ(r.face_mask.at<float>(r.image.rows - 1, r.image.cols - 1), 0.0f);
  const nlohmann::json summary = portrait_summary(r, tiny_options());
  EXPECT_EQ(summary["width"], r.image.cols);
  EXPECT_EQ(summary["optimize"]["iterations"], 6);
  EXPECT_TRUE(summary.contains("warp"));
}

TEST(PortraitStage, TheShapeReachesThePictureAndNotTheBaseline) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  PortraitOptions flat = tiny_options();
  flat.geometry = false;
  const PortraitResult ours =
      run_portrait(in.photo, in.style, in.geo, in.geo.texture, tiny_options(), {}, nullptr);
  const PortraitResult plain =
      run_portrait(in.photo, in.style, in.geo, in.geo.texture, flat, {}, nullptr);
  EXPECT_EQ(plain.warp.control_points, 0);
  EXPECT_EQ(cv::countNonZero(plain.face_mask), 0);
  // Landmarks found on each start picture against the translated ones: the warped photo with
  // the deformed head has moved towards them, the photo has not.
  const PortraitDescriptors warped =
      describe_portrait(ours.start, ours.face_mesh, ours.target_landmarks);
  const PortraitDescriptors photo =
      describe_portrait(plain.start, plain.face_mesh, plain.target_landmarks);
  ASSERT_TRUE(warped.landmark_nme && photo.landmark_nme)
      << warped.landmark_error << photo.landmark_error;
  EXPECT_LT(*warped.landmark_nme, 0.8 * *photo.landmark_nme)
      << *warped.landmark_nme << " vs " << *photo.landmark_nme;
  EXPECT_EQ(warped.identity.size(), 1024u);
  EXPECT_FALSE(warped.style.empty());
}

TEST(PortraitStage, AFixedSeedGivesTheSamePicture) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  const PortraitResult a =
      run_portrait(in.photo, in.style, in.geo, in.geo.texture, tiny_options(), {}, nullptr);
  const PortraitResult b =
      run_portrait(in.photo, in.style, in.geo, in.geo.texture, tiny_options(), {}, nullptr);
  EXPECT_EQ(cv::norm(a.image, b.image, cv::NORM_INF), 0.0);
}

TEST(PortraitBust, APersonWithHairAndShouldersInOneMeshInTheCanonicalPose) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  const PortraitResult portrait =
      run_portrait(in.photo, in.style, in.geo, in.geo.texture, tiny_options(), {}, nullptr);
  const BustResult bust = build_bust(portrait, in.geo);
  ASSERT_NO_THROW(render::validate_mesh(bust.mesh));
  EXPECT_GT(bust.mesh.faces.rows(), 1000);
  EXPECT_EQ(bust.matte.size(), portrait.image.size());
  // Grace Hopper's cap, hair and shoulders: far more than the face mask.
  EXPECT_GT(bust.coverage_ratio, 1.5) << bust.coverage_ratio;
  EXPECT_GT(bust.person_fraction, 0.3);
  EXPECT_LT(bust.person_fraction, 0.95);
  // The seam is no harder an edge than the picture's own nearby.
  EXPECT_GT(bust.nearby_step, 0.0);
  EXPECT_LE(bust.seam_step, 1.5 * bust.nearby_step) << bust.seam_step << " " << bust.nearby_step;
  // Nor a steeper one than the surfaces on either side.
  EXPECT_LE(bust.seam_depth_step, std::max(bust.face_depth_step, bust.rest_depth_step))
      << bust.seam_depth_step << " " << bust.face_depth_step << " " << bust.rest_depth_step;
  // The face part of the bust is where the face model is: the canonical frame, not the photo's.
  Eigen::Vector3d bust_face = Eigen::Vector3d::Zero(),
                  model_face = in.geo.mesh.vertices.colwise().mean();
  int n = 0;
  for (Eigen::Index v = 0; v < bust.mesh.vertices.rows(); ++v) {
    const double x = bust.mesh.uv(v, 0) * portrait.image.cols,
                 y = bust.mesh.uv(v, 1) * portrait.image.rows;
    if (portrait.face_mask.at<float>(static_cast<int>(y), static_cast<int>(x)) > 0.99f) {
      bust_face += bust.mesh.vertices.row(v).transpose();
      ++n;
    }
  }
  ASSERT_GT(n, 10);
  bust_face /= n;
  const double face_width =
      in.geo.mesh.vertices.col(0).maxCoeff() - in.geo.mesh.vertices.col(0).minCoeff();
  EXPECT_LT(std::hypot(bust_face.x() - model_face.x(), bust_face.y() - model_face.y()),
            0.1 * face_width);
  EXPECT_GT(bust.size_m, 0.2);

  // The outline follows the matte's edge, not the grid's staircase a few pixels inside it: at
  // the outline's vertices (on edges of one triangle, off the picture's border) the matte is
  // about one half.
  const std::vector<int> outline =
      render::boundary_vertices(bust.mesh.faces, bust.mesh.vertices.rows());
  std::vector<float> matte_there;
  for (const int v : outline) {
    const float x = static_cast<float>(bust.mesh.uv(v, 0) * portrait.image.cols - 0.5),
                y = static_cast<float>(bust.mesh.uv(v, 1) * portrait.image.rows - 0.5);
    if (x < 2 || y < 2 || x > portrait.image.cols - 3 || y > portrait.image.rows - 3) continue;
    cv::Mat value;
    cv::getRectSubPix(bust.matte, cv::Size(1, 1), cv::Point2f(x, y), value);
    matte_there.push_back(value.at<float>(0, 0));
  }
  ASSERT_GT(matte_there.size(), 50u);
  std::nth_element(matte_there.begin(), matte_there.begin() + matte_there.size() / 2,
                   matte_there.end());
  EXPECT_NEAR(matte_there[matte_there.size() / 2], 0.5, 0.15);
  EXPECT_GT(bust.outline_offset_px, 0.5);  // the grid had left them inside
  EXPECT_LT(bust.outline_offset_px, 4.0);  // by less than a cell
}

TEST(PortraitBust, NoBustWithoutAWarpOrWithoutAPerson) {
  SKIP_WITHOUT_PHOTOS();
  const Inputs& in = inputs();
  PortraitOptions flat = tiny_options();
  flat.geometry = false;
  const PortraitResult plain =
      run_portrait(in.photo, in.style, in.geo, in.geo.texture, flat, {}, nullptr);
  EXPECT_THROW(build_bust(plain, in.geo), Error);
  // A blank wall: the matte finds nobody.
  PortraitResult wall;
  wall.image = cv::Mat(128, 96, CV_8UC3, cv::Scalar(200, 200, 200));
  wall.photo = wall.image;
  wall.face_mask = cv::Mat::zeros(wall.image.size(), CV_32F);
  wall.warp.map.create(wall.image.size(), CV_32FC2);
  for (int y = 0; y < 128; ++y)
    for (int x = 0; x < 96; ++x) wall.warp.map.at<cv::Vec2f>(y, x) = {float(x), float(y)};
  try {
    build_bust(wall, in.geo);
    ADD_FAILURE() << "a bust of a blank wall";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("no person"), std::string::npos) << e.what();
  }
}

TEST(PortraitStage, JobOptionsFollowThePresetAndTheJobsCounts) {
  JobParams params;
  params.preset = "fast";
  const PortraitOptions fast = job_portrait_options(params, "", "");
  EXPECT_EQ(fast.max_side, 512);
  params.iterations = texture::texture_preset("fast").iterations / 2;
  params.view_size = 96;
  params.portrait_guide_weight = 3;
  const PortraitOptions halved = job_portrait_options(params, "", "");
  EXPECT_EQ(halved.style.iterations, (fast.style.iterations + 1) / 2);
  EXPECT_EQ(halved.style.view_size, 96);
  EXPECT_EQ(halved.style.guide_weight, 3);
  PortraitOptions bad = tiny_options();
  bad.style.guide_weight = -1;
  try {
    bad.Check();
    ADD_FAILURE() << "a negative guide weight passed";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("portrait_guide_weight"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace p3d::portrait
