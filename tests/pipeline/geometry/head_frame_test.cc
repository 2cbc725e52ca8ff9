#include "pipeline/geometry/head_frame.h"
#include "tests/support/test_assets.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

namespace p3d::geometry {
namespace {

// The canonical head (left-right symmetric) in pixels, turned by the given angles.
face::Mesh468 posed_head(double yaw, double pitch = 0, double roll = 0) {
  const Eigen::Matrix3d rotation = face::head_rotation(yaw, pitch, roll);
  face::Mesh468 mesh;
  for (const face::Point3& p : face::canonical_head().points) {
    const Eigen::Vector3d q =
        12.0 * rotation * Eigen::Vector3d(p[0], p[1], p[2]) + Eigen::Vector3d(300, 260, 40);
    mesh.push_back({q.x(), q.y(), q.z()});
  }
  return mesh;
}

double largest_move(const Landmarks68& a, const Landmarks68& b, int first, int last) {
  double worst = 0;
  for (int i = first; i <= last; ++i) {
    worst = std::max(worst, std::hypot(a[i][0] - b[i][0], a[i][1] - b[i][1]));
  }
  return worst;
}

TEST(HeadFrame, ATurnedTiltedHeadIsLeftPitchedAboutTheImagesXAxis) {
  const face::Mesh468 mesh = posed_head(28, 9, 4);
  const face::HeadPose turn = head_frame_turn(face::estimate_head_pose(mesh));
  const render::Vertices head = turn_vertices(face_mesh(mesh).vertices, turn, true);
  face::Mesh468 points;
  for (Eigen::Index i = 0; i < head.rows(); ++i)
    points.push_back({head(i, 0), head(i, 1), head(i, 2)});
  const face::HeadPose left = face::estimate_head_pose(points);
  EXPECT_NEAR(left.yaw_deg, 0, 1e-6);
  EXPECT_NEAR(left.roll_deg, 0, 1e-6);
  EXPECT_NEAR(left.pitch_deg, 9, 1e-6);
  // ... and turned back, the head frame gives the head's own points.
  const render::Vertices back = turn_vertices(head, turn, false);
  EXPECT_LT((back - face_mesh(mesh).vertices).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(HeadFrame, AFrontalFaceKeepsItsLandmarks) {
  const face::FaceAnalyzer& analyzer = *face::FaceAnalyzer::shared();
  const face::Mesh468 mesh = posed_head(0);
  Landmarks68 landmarks = analyzer.mesh_to_landmarks68(mesh);
  for (size_t i = 0; i < landmarks.size(); ++i) {  // a detector's own offsets from the mesh
    landmarks[i][0] += std::sin(1.7 * i) * 3;
    landmarks[i][1] += std::cos(2.3 * i) * 3;
  }
  const Landmarks68 frontal =
      frontal_landmarks(analyzer, landmarks, mesh, face::estimate_head_pose(mesh));
  EXPECT_LT(largest_move(frontal, landmarks, 0, 67), 1e-6);
}

// A 2D detector slides a turned face's far jaw along the silhouette. That slide must not reach
// the frontal landmarks, and a slide of the near side (what the detector sees well) must; so
// must what the detector says of either eye.
TEST(HeadFrame, OnlyTheSeenSideOfATurnedJawKeepsTheDetectorsOffset) {
  const face::FaceAnalyzer& analyzer = *face::FaceAnalyzer::shared();
  double far_move = 1e9, near_move = 0, eye_move = 1e9;
  for (const double yaw : {30.0, -30.0}) {
    const face::Mesh468 mesh = posed_head(yaw);
    const face::HeadPose turn = face::estimate_head_pose(mesh);
    const Landmarks68 on_mesh = analyzer.mesh_to_landmarks68(mesh);
    Landmarks68 slid = on_mesh;
    for (int i = 1; i <= 5; ++i) slid[i][1] += 15;  // the image-left jaw, downwards
    const double move = largest_move(frontal_landmarks(analyzer, slid, mesh, turn),
                                     frontal_landmarks(analyzer, on_mesh, mesh, turn), 1, 5);
    far_move = std::min(far_move, move);
    near_move = std::max(near_move, move);
  }
  // ... at a stronger turn too, where the far eye's outer corner faces the photo at a grazing
  // angle.
  for (const double yaw : {40.0, -40.0}) {
    const face::Mesh468 mesh = posed_head(yaw);
    const face::HeadPose turn = face::estimate_head_pose(mesh);
    const Landmarks68 on_mesh = analyzer.mesh_to_landmarks68(mesh);
    Landmarks68 eye = on_mesh;
    for (int i = 36; i <= 41; ++i) eye[i][1] += 6;  // the image-left eye
    const Landmarks68 moved = frontal_landmarks(analyzer, eye, mesh, turn);
    const Landmarks68 still = frontal_landmarks(analyzer, on_mesh, mesh, turn);
    for (int i = 36; i <= 41; ++i) eye_move = std::min(eye_move, largest_move(moved, still, i, i));
  }
  EXPECT_LT(far_move, 1.5);
  EXPECT_GT(near_move, 12);
  EXPECT_NEAR(eye_move, 6, 0.5);
}

}  // namespace
}  // namespace p3d::geometry
