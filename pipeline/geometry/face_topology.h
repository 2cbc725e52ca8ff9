#pragma once
// The canonical face-mesh topology: the 468-point MediaPipe triangulation with its UV layout
// and the 68 iBUG landmark vertices, subdivided to a dense mesh. Subdivision is linear in the
// 468 input points, so it is kept as a sparse matrix built once and applied per photo.

#include <array>
#include <vector>

#include <Eigen/Sparse>

#include "pipeline/render/mesh.h"

namespace p3d::geometry {

inline constexpr int kFaceMeshPoints = 468;
inline constexpr int kLandmarks = 68;
inline constexpr int kJawPoints = 17;  // iBUG points 0-16, the jaw line

struct FaceTopology {
  // Over kFaceMeshPoints vertices, wound as mesh.h says: the asset's triangles plus a fill
  // of the mouth opening, so the face's outline is the only boundary.
  render::Faces faces;
  render::TexCoords uv;               // kFaceMeshPoints x 2
  render::Faces mouth_fill;           // the faces that fill the mouth opening (the last ones)
  std::array<int, kLandmarks> vtx68;  // mesh vertex of each iBUG landmark
};

// Reads the facemesh_coords asset (tri468, uv468, vtx68). Throws p3d::Error on a bad file.
FaceTopology load_face_topology();

// Loop subdivision of a topology: positions with Loop's smoothing rules (boundary curves
// get the cubic B-spline rules), texture coordinates by midpoints so the UV layout keeps its
// shape. The first `coarse_vertices` vertices of the dense mesh are the input vertices, so
// landmark ids stay valid.
struct Subdivision {
  int coarse_vertices = 0;
  render::Faces faces;                    // dense faces
  Eigen::SparseMatrix<double> positions;  // dense x coarse: dense positions = positions * coarse
  Eigen::SparseMatrix<double> texcoords;  // dense x coarse, midpoint rule
};

// `rounds` rounds of subdivision (0 = the input topology). Each round quadruples the faces.
Subdivision subdivide(const render::Faces& faces, int coarse_vertices, int rounds);

// The dense mesh of a face: 468 points (photo frame, see mesh.h) through the subdivision.
render::Mesh dense_face_mesh(const Subdivision& subdivision, const render::TexCoords& coarse_uv,
                             const render::Vertices& points);

}  // namespace p3d::geometry
