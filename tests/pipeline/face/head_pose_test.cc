#include "pipeline/face/head_pose.h"

#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/render/camera.h"
#include "proto/error.h"
#include "tests/support/test_assets.h"

namespace p3d::face {
namespace {

// The canonical head scaled to pixels, turned by `rotation` and moved into an image.
Mesh468 posed_head(const Eigen::Matrix3d& rotation, double scale, const Eigen::Vector3d& at) {
  Mesh468 mesh;
  for (const Point3& p : canonical_head().points) {
    const Eigen::Vector3d q = scale * rotation * Eigen::Vector3d(p[0], p[1], p[2]) + at;
    mesh.push_back({q.x(), q.y(), q.z()});
  }
  return mesh;
}

TEST(HeadPoseTest, RecoversTheTurnScaleAndPlaceOfAPosedHead) {
  const Eigen::Vector3d at(310, 240, 55);
  for (const auto& [yaw, pitch, roll] : std::vector<std::array<double, 3>>{
           {0, 0, 0}, {25, 0, 0}, {-35, 10, 0}, {15, -20, 8}, {-5, 5, -12}}) {
    const HeadPose pose = estimate_head_pose(posed_head(head_rotation(yaw, pitch, roll), 11.5, at));
    EXPECT_NEAR(pose.yaw_deg, yaw, 1e-6);
    EXPECT_NEAR(pose.pitch_deg, pitch, 1e-6);
    EXPECT_NEAR(pose.roll_deg, roll, 1e-6);
    EXPECT_NEAR(pose.scale, 11.5, 1e-9);
    EXPECT_LT(pose.rms_px, 1e-6);
  }
}

TEST(HeadPoseTest, FrontalizeTakesOnlyTheTurnOut) {
  const Eigen::Vector3d at(200, 180, 30);
  const Mesh468 frontal = posed_head(Eigen::Matrix3d::Identity(), 9, at);
  const Mesh468 turned = posed_head(head_rotation(30, -12, 6), 9, at);
  const Mesh468 back = frontalize(turned, estimate_head_pose(turned));
  const HeadPose reference = estimate_head_pose(frontal);
  const HeadPose again = estimate_head_pose(back);
  EXPECT_NEAR(again.yaw_deg, 0, 1e-6);
  EXPECT_NEAR(again.pitch_deg, 0, 1e-6);
  EXPECT_NEAR(again.roll_deg, 0, 1e-6);
  // Same size, and the head turned about its centre: the frontalised head is the frontal one
  // moved as a whole, its centre kept.
  for (size_t i = 0; i < frontal.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      EXPECT_NEAR(back[i][k] - frontal[i][k], back[0][k] - frontal[0][k], 1e-6);
    }
  }
  EXPECT_NEAR(again.scale, reference.scale, 1e-9);
  EXPECT_LT((again.centre - estimate_head_pose(turned).centre).norm(), 1e-6);
}

TEST(HeadPoseTest, PositiveYawIsTheRenderersYawAndMovesTheNoseRight) {
  // A photo of pose (yaw, pitch) must look like the frontal result's view at that yaw and pitch.
  render::Mesh mesh;
  mesh.vertices = render::Vertices(3, 3);
  mesh.vertices << 0, 0, 0, 1, 0, 0, 0, 1, 1;
  const render::Camera camera = render::orbit_camera(mesh, 20, -10, 64, 64);
  EXPECT_LT((camera.rotation - head_rotation(20, -10, 0)).cwiseAbs().maxCoeff(), 1e-12);
  // Vertex 4 is the nose tip, the point nearest the viewer.
  const Mesh468 turned = posed_head(head_rotation(20, 0, 0), 10, Eigen::Vector3d::Zero());
  const Mesh468 frontal = posed_head(Eigen::Matrix3d::Identity(), 10, Eigen::Vector3d::Zero());
  EXPECT_GT(turned[4][0], frontal[4][0] + 5);
  // Positive roll turns the face clockwise on screen (y down): the outer corner of the eye on
  // the image's left (33) moves up, the one on its right (263) down.
  const Mesh468 rolled = posed_head(head_rotation(0, 0, 10), 10, Eigen::Vector3d::Zero());
  EXPECT_LT(rolled[33][1], frontal[33][1] - 1);
  EXPECT_GT(rolled[263][1], frontal[263][1] + 1);
}

TEST(HeadPoseTest, RejectsAMeshOfAnotherSize) {
  EXPECT_THROW(estimate_head_pose(Mesh468(100)), Error);
}

TEST(HeadPoseTest, APhotosFaceIsUprightAndNearFrontal) {
  const std::filesystem::path photo =
      std::filesystem::path(P3D_SOURCE_DIR) / ".deps" / "test-photos" / "grace_hopper.jpg";
  if (!std::filesystem::exists(photo)) GTEST_SKIP() << "test photos not installed";
  const FaceResult r = FaceAnalyzer::shared()->analyze(core::read_image_file(photo, "photo"));
  // A photo's face is upright and near frontal: its pose says so.
  const HeadPose pose = estimate_head_pose(r.face.mesh468);
  EXPECT_LT(std::abs(pose.yaw_deg), 15);
  EXPECT_LT(std::abs(pose.roll_deg), 10);
}

}  // namespace
}  // namespace p3d::face
