#include "pipeline/render/mesh.h"

#include <gtest/gtest.h>

namespace p3d::render {
namespace {

TEST(MeshBoundary, EdgesOfOneFaceAreTheBoundary) {
  // A square of two triangles (0 1 2, 0 2 3) beside a fifth, unused vertex 4.
  Faces faces(2, 3);
  faces << 0, 1, 2, 0, 2, 3;
  const std::vector<std::array<int, 2>> edges = boundary_edges(faces);
  // The diagonal 0-2 has two faces; the four sides have one each.
  EXPECT_EQ(edges, (std::vector<std::array<int, 2>>{{0, 1}, {0, 3}, {1, 2}, {2, 3}}));
  EXPECT_EQ(boundary_vertices(faces, 5), (std::vector<int>{0, 1, 2, 3}));
}

TEST(MeshBoundary, AClosedSurfaceHasNone) {
  Faces tetrahedron(4, 3);
  tetrahedron << 0, 1, 2, 0, 3, 1, 1, 3, 2, 2, 3, 0;
  EXPECT_TRUE(boundary_edges(tetrahedron).empty());
  EXPECT_TRUE(boundary_vertices(tetrahedron, 4).empty());
}

}  // namespace
}  // namespace p3d::render
