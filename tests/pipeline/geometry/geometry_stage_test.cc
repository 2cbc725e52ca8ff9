#include <filesystem>

#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/evaluation/pose_evaluation.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"
#include "tests/support/test_assets.h"

namespace p3d::geometry {
namespace {

TEST(GeometryStageTest, PhotoAndArtworkGiveADeformedTexturedMesh) {
  const std::filesystem::path photos = P3D_SOURCE_DIR "/.deps/test-photos";
  if (!std::filesystem::exists(photos / "grace_hopper.jpg") ||
      !std::filesystem::exists(photos / "messi5.jpg")) {
    GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  }
  const cv::Mat content = core::read_image_file(photos / "grace_hopper.jpg", "content image");
  const cv::Mat style = core::read_image_file(photos / "messi5.jpg", "style image");
  GeometryOptions options;
  options.texture_size = 256;
  int steps = 0;
  const GeometryResult r =
      run_geometry(content, style, options, [&](const StepTime&, int done, int total) {
        EXPECT_EQ(done, ++steps);
        EXPECT_EQ(total, 6);
      });
  EXPECT_EQ(steps, 6);
  EXPECT_EQ(r.content.landmarks.size(), 68u);
  EXPECT_FALSE(r.content.detector.empty());
  EXPECT_GE(r.mesh.vertices.rows(), 5000);
  EXPECT_EQ(r.mesh.faces.rows(), r.content_mesh.faces.rows());
  EXPECT_LT(r.landmark_residual_px, 0.5);
  // The mesh lies on the face: its landmark vertices project near the detected landmarks.
  double error = 0;
  for (int i = 17; i < 68; ++i) {
    const auto v = r.content_mesh.vertices.row(r.landmark_vertices[i]);
    error += std::hypot(v(0) - r.content.landmarks[i][0], v(1) - r.content.landmarks[i][1]);
  }
  const double eyes = std::hypot(r.content.landmarks[45][0] - r.content.landmarks[36][0],
                                 r.content.landmarks[45][1] - r.content.landmarks[36][1]);
  EXPECT_LT(error / 51 / eyes, 0.1);
  EXPECT_EQ(r.texture.size(), cv::Size(256, 256));
  EXPECT_GT(r.texture_photo_fraction, 0.5);
  // The translation pushed this pair's inner lips past each other; the deformed mesh keeps them
  // in order (upper above lower, y down), column by column across the mouth.
  EXPECT_GT(r.mouth_order.crossed_px, 1.0);
  for (const auto& [upper, lower] : {std::pair{61, 67}, {62, 66}, {63, 65}}) {
    EXPECT_GT(r.mesh.vertices(r.landmark_vertices[lower], 1) -
                  r.mesh.vertices(r.landmark_vertices[upper], 1),
              -0.5)
        << upper << "-" << lower;
  }
  // k = 0 keeps the photo's landmarks and so the mesh (in the canonical frame).
  options.scale = 0;
  const GeometryResult none = run_geometry(content, style, options);
  EXPECT_LT((none.mesh.vertices - none.content_mesh_canonical.vertices).cwiseAbs().maxCoeff(),
            1e-6);
  // The canonical frame is the photo's turned about the head: the same mesh, rigidly moved,
  // except the few points of the side the photo sees less squarely, which take the seen side's
  // shape (unseen_side.h), by a little on this near-frontal photo.
  const render::Vertices moved =
      canonical_to_photo(none, none.content_mesh_canonical.vertices) - none.content_mesh.vertices;
  const Eigen::Index n = moved.rows();
  int rigid = 0;
  for (Eigen::Index i = 0; i < n; ++i) rigid += moved.row(i).norm() < 1e-6;
  const double width =
      none.content_mesh.vertices.col(0).maxCoeff() - none.content_mesh.vertices.col(0).minCoeff();
  EXPECT_GT(rigid, n / 2);
  EXPECT_LT(moved.rowwise().norm().maxCoeff(), 0.05 * width);
  options.scale = 3;
  EXPECT_THROW(run_geometry(content, style, options), Error);
}

cv::Mat test_photo(const char* name) {
  const std::filesystem::path path =
      std::filesystem::path(P3D_SOURCE_DIR) / ".deps/test-photos" / name;
  return std::filesystem::exists(path) ? core::read_image_file(path, name) : cv::Mat();
}

// The photo-textured mesh of a result seen at a yaw, on white: a face of known turn.
cv::Mat turned_face(const GeometryResult& r, double yaw) {
  render::RenderOptions ro;
  ro.texture_width = r.texture.cols;
  ro.texture_height = r.texture.rows;
  ro.cull_back_faces = true;
  const render::Camera camera =
      render::orbit_camera(r.content_mesh_canonical, yaw, 0, 400, 400, 0.6);
  return render::shade(render::render(r.content_mesh_canonical, camera, ro), r.texture,
                       cv::Scalar::all(255));
}

double mean_abs_x_offset(const render::Vertices& a, const render::Vertices& b) {
  return (a.col(0).array() - a.col(0).mean() - (b.col(0).array() - b.col(0).mean())).abs().mean();
}

TEST(GeometryStageTest, ATurnedPhotoAndATurnedArtworkGiveTheFrontalResult) {
  const cv::Mat photo = test_photo("grace_hopper.jpg"), art = test_photo("messi5.jpg");
  if (photo.empty() || art.empty()) GTEST_SKIP() << "test photos not installed";
  GeometryOptions options;
  options.texture_size = 256;
  const GeometryResult frontal = run_geometry(photo, art, options);
  const cv::Mat turned = turned_face(frontal, 30);
  const GeometryResult from_turned_photo = run_geometry(turned, art, options);
  // The pose is measured: the render is the frontal mesh turned by 30 degrees on top of the
  // photo's own pose.
  EXPECT_NEAR(from_turned_photo.content.pose.yaw_deg, 30 + frontal.content.pose.yaw_deg, 6);
  // ... and taken out: the result's shape is the frontal result's, not a turned one. Compare
  // each vertex's x about the centre, in units of the face width.
  const auto width = [](const render::Mesh& m) {
    return m.vertices.col(0).maxCoeff() - m.vertices.col(0).minCoeff();
  };
  const double scale = width(frontal.mesh) / width(from_turned_photo.mesh);
  EXPECT_LT(mean_abs_x_offset(frontal.mesh.vertices, from_turned_photo.mesh.vertices * scale) /
                width(frontal.mesh),
            0.03);
  // A turned artwork changes the translated shape much less than its turn would.
  const GeometryResult from_turned_art = run_geometry(photo, turned, options);
  const GeometryResult from_frontal_art = run_geometry(photo, turned_face(frontal, 0), options);
  EXPECT_NEAR(from_turned_art.style.pose.yaw_deg, from_frontal_art.style.pose.yaw_deg + 30, 6);
  EXPECT_LT(mean_abs_x_offset(from_turned_art.mesh.vertices, from_frontal_art.mesh.vertices) /
                width(from_frontal_art.mesh),
            0.03);
}

TEST(GeometryStageTest, MirroredInputsGiveAMirroredResult) {
  const cv::Mat photo = test_photo("grace_hopper.jpg"), art = test_photo("messi5.jpg");
  if (photo.empty() || art.empty()) GTEST_SKIP() << "test photos not installed";
  cv::Mat photo_m, art_m;
  cv::flip(photo, photo_m, 1);
  cv::flip(art, art_m, 1);
  GeometryOptions options;
  options.texture_size = 256;
  const GeometryResult a = run_geometry(photo, art, options);
  const GeometryResult b = run_geometry(photo_m, art_m, options);
  // The pose refinement searches the image and its mirror image alike (pose_refinement.h).
  EXPECT_NEAR(a.content.pose.yaw_deg, -b.content.pose.yaw_deg, 0.01);
  EXPECT_NEAR(a.style.pose.yaw_deg, -b.style.pose.yaw_deg, 0.01);
  EXPECT_NEAR(a.content.pose.roll_deg, -b.content.pose.roll_deg, 0.01);
  EXPECT_NEAR(a.style.pose.roll_deg, -b.style.pose.roll_deg, 0.01);
  // Vertex by vertex through the UV layout's mirror (u -> 1 - u), x mirrored about the centre.
  EXPECT_LT(evaluation::mirror_rms(a.mesh, b.mesh), 0.01);
}

}  // namespace
}  // namespace p3d::geometry
