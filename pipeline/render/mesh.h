#pragma once
// A textured triangle mesh in the photo's frame: x right and y down in content-image pixels,
// z away from the camera (smaller z is closer), so the frame is right-handed. Faces wind so
// that cross(b - a, c - a) points towards the camera (-z) for surfaces facing it.

#include <array>
#include <vector>

#include <Eigen/Core>

namespace p3d::render {

using Vertices = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
using Faces = Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>;
using TexCoords = Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>;

struct Mesh {
  Vertices vertices;  // N x 3
  Faces faces;        // F x 3, indices into vertices
  TexCoords uv;       // N x 2 in [0, 1]; v grows downwards (texture row = v * height)
};

// Throws p3d::Error(kInvalidArgument) unless the sizes agree, indices are in range and every
// value is finite.
void validate_mesh(const Mesh& mesh);

// Unit normal of each face (F x 3), zero for degenerate faces.
Vertices face_normals(const Mesh& mesh);

// Area-weighted vertex normals (N x 3), unit length; zero for isolated vertices.
Vertices vertex_normals(const Mesh& mesh);

// The edges only one face has (the mesh's open boundary), each as (lower, higher) vertex index,
// in increasing order.
std::vector<std::array<int, 2>> boundary_edges(const Faces& faces);

// The vertices on those edges, each once, in increasing order; indices below `vertex_count`.
std::vector<int> boundary_vertices(const Faces& faces, Eigen::Index vertex_count);

}  // namespace p3d::render
