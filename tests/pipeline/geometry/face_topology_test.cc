#include <gtest/gtest.h>

#include "pipeline/geometry/face_topology.h"
#include "pipeline/render/mesh.h"
#include "proto/error.h"
#include "tests/pipeline/geometry/synthetic_face.h"

namespace p3d::geometry {
namespace {

TEST(FaceTopologyTest, CanonicalMeshFacesTheCamera) {
  const FaceTopology t = load_face_topology();
  EXPECT_EQ(t.faces.rows(), 880 + 18);  // the asset's and the mouth's 20-gon
  EXPECT_EQ(t.uv.rows(), kFaceMeshPoints);
  EXPECT_EQ(t.vtx68[8], 152);  // chin
  render::Mesh m{testing::dome_points(t), t.faces, t.uv};
  const render::Vertices n = render::face_normals(m);
  EXPECT_EQ((n.col(2).array() < 0).count(), n.rows());
}

TEST(SubdivisionTest, TwoRoundsGiveADenseMeshWithTheSameLayout) {
  const FaceTopology t = load_face_topology();
  const Subdivision s = subdivide(t.faces, kFaceMeshPoints, 2);
  EXPECT_EQ(s.faces.rows(), 16 * t.faces.rows());
  EXPECT_GE(s.positions.rows(), 5000);
  // Affine invariance: every row of both maps sums to one.
  const Eigen::VectorXd ones = Eigen::VectorXd::Ones(kFaceMeshPoints);
  EXPECT_NEAR(
      (s.positions * ones - Eigen::VectorXd::Ones(s.positions.rows())).cwiseAbs().maxCoeff(), 0.0,
      1e-12);
  EXPECT_NEAR(
      (s.texcoords * ones - Eigen::VectorXd::Ones(s.texcoords.rows())).cwiseAbs().maxCoeff(), 0.0,
      1e-12);
  const render::Mesh dense = dense_face_mesh(s, t.uv, testing::dome_points(t));
  render::validate_mesh(dense);
  // The original vertices keep their ids and UVs; a flat mesh stays flat.
  EXPECT_TRUE(dense.uv.topRows(kFaceMeshPoints).isApprox(t.uv));
  render::Vertices flat = testing::dome_points(t);
  flat.col(2).setConstant(3.0);
  const render::Mesh flat_dense = dense_face_mesh(s, t.uv, flat);
  EXPECT_NEAR((flat_dense.vertices.col(2).array() - 3.0).abs().maxCoeff(), 0.0, 1e-9);
  // One open surface facing the camera: the 36-vertex face outline is its only boundary (the
  // mouth is closed), and it grows with the edges.
  EXPECT_EQ(render::boundary_vertices(t.faces, kFaceMeshPoints).size(), 36u);
  EXPECT_EQ(render::boundary_vertices(dense.faces, dense.vertices.rows()).size(), 144u);
  const render::Vertices n = render::face_normals(dense);
  EXPECT_EQ((n.col(2).array() < 0).count(), n.rows());
  EXPECT_THROW(dense_face_mesh(s, t.uv, flat.topRows(10)), Error);
}

}  // namespace
}  // namespace p3d::geometry
