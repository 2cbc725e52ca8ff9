#include "pipeline/reenactment/mouth_interior.h"

#include <gtest/gtest.h>

#include <set>

#include "pipeline/geometry/face_topology.h"
#include "pipeline/reenactment/reenactment_clip.h"
#include "proto/error.h"
#include "tests/pipeline/geometry/synthetic_face.h"

namespace p3d::reenactment {
namespace {

render::Mesh face_mesh(int rounds) {
  const geometry::FaceTopology t = geometry::load_face_topology();
  const geometry::Subdivision s = geometry::subdivide(t.faces, geometry::kFaceMeshPoints, rounds);
  return geometry::dense_face_mesh(s, t.uv, geometry::testing::dome_points(t));
}

// The copies are the mouth fill's vertices, the inner lip contour among them, at the places of
// the vertices they copy; their texture coordinates are in the patch, which no face texel uses.
TEST(MouthInteriorTest, TheFillGetsCopiesWhoseTextureIsAPatchTheFaceDoesNotUse) {
  const geometry::FaceTopology t = geometry::load_face_topology();
  render::Mesh coarse{geometry::testing::dome_points(t), t.faces, t.uv};
  const MouthInterior inner = add_mouth_interior(coarse);
  std::set<int> fill;
  for (Eigen::Index f = 0; f < t.mouth_fill.rows(); ++f) {
    for (int k = 0; k < 3; ++k) fill.insert(t.mouth_fill(f, k));
  }
  EXPECT_EQ(std::set<int>(inner.copied.begin(), inner.copied.end()), fill);
  for (const int lip : {13, 14, 78, 308}) EXPECT_TRUE(fill.count(lip)) << lip;

  const render::Mesh dense = face_mesh(2);
  const MouthInterior m = add_mouth_interior(dense);
  ASSERT_EQ(m.mesh.vertices.rows(), dense.vertices.rows() + Eigen::Index(m.copied.size()));
  render::validate_mesh(m.mesh);
  double patch_u = 0, patch_v = 0;
  for (size_t i = 0; i < m.copied.size(); ++i) {
    const Eigen::Index row = dense.vertices.rows() + Eigen::Index(i);
    EXPECT_EQ(m.mesh.vertices.row(row), dense.vertices.row(m.copied[i]));
    patch_u = std::max(patch_u, m.mesh.uv(row, 0));
    patch_v = std::max(patch_v, m.mesh.uv(row, 1));
  }
  EXPECT_LT(patch_u, 0.13);
  EXPECT_LT(patch_v, 0.07);
  for (Eigen::Index v = 0; v < dense.uv.rows(); ++v) {
    EXPECT_FALSE(dense.uv(v, 0) < patch_u && dense.uv(v, 1) < patch_v) << v;
  }
  // Only the fill faces moved to the copies.
  const Eigen::Index fill_faces = 16 * t.mouth_fill.rows();
  const Eigen::Index kept = dense.faces.rows() - fill_faces;
  EXPECT_EQ(m.mesh.faces.topRows(kept), dense.faces.topRows(kept));
  EXPECT_GE(m.mesh.faces.bottomRows(fill_faces).minCoeff(), dense.vertices.rows());
  EXPECT_THROW(add_mouth_interior(render::Mesh{dense.vertices, dense.faces.topRows(5), dense.uv}),
               Error);
}

// A closed mouth shows none of the patch; an open one shows teeth under the upper lip and the
// throat below them.
TEST(MouthInteriorTest, AnOpenMouthShowsTeethAboveTheThroat) {
  const geometry::FaceTopology t = geometry::load_face_topology();
  const geometry::Subdivision s = geometry::subdivide(t.faces, geometry::kFaceMeshPoints, 1);
  const render::Vertices points = geometry::testing::dome_points(t);
  Rig rig;
  rig.mesh = geometry::dense_face_mesh(s, t.uv, points);
  rig.rest = rig.mesh.vertices;
  // The jaw drops: the face-mesh points below the middle of the mouth move down, and the dense
  // mesh with them.
  const double middle = 0.5 * (t.uv(13, 1) + t.uv(14, 1));
  render::Vertices drop = render::Vertices::Zero(points.rows(), 3);
  for (Eigen::Index v = 0; v < points.rows(); ++v) {
    if (t.uv(v, 1) > middle) drop(v, 1) = 0.3 * (points(308, 0) - points(78, 0));
  }
  const exporter::MorphTarget jaw{"jaw", s.positions * drop};
  Motion motion;
  motion.targets = {jaw};
  motion.frames = {0, 1};
  motion.weights = {{0.0}, {1.0}};
  motion.rotations = {Eigen::Quaterniond::Identity(), Eigen::Quaterniond::Identity()};
  const cv::Mat texture = paint_mouth_interior(cv::Mat(256, 256, CV_8UC3, cv::Scalar::all(128)));

  auto count = [](const cv::Mat& frame, bool teeth, double* mean_y) {
    int n = 0;
    double sum_y = 0;
    for (int y = 0; y < frame.rows; ++y) {
      for (int x = 0; x < frame.cols; ++x) {
        const cv::Vec3b c = frame.at<cv::Vec3b>(y, x);
        const bool hit = teeth ? c[2] > 190 && c[2] < 240 && c[0] < c[2] - 8 : c[2] < 60;
        n += hit;
        sum_y += hit ? y : 0;
      }
    }
    if (mean_y) *mean_y = n ? sum_y / n : 0;
    return n;
  };
  const cv::Mat closed = render_frame(rig, texture, motion, 0, 128);
  EXPECT_EQ(count(closed, true, nullptr), 0);
  EXPECT_EQ(count(closed, false, nullptr), 0);
  const cv::Mat open = render_frame(rig, texture, motion, 1, 128);
  double teeth_y = 0, throat_y = 0;
  EXPECT_GT(count(open, true, &teeth_y), 10);
  EXPECT_GT(count(open, false, &throat_y), 10);
  EXPECT_LT(teeth_y, throat_y);
}

}  // namespace
}  // namespace p3d::reenactment
