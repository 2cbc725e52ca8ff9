#include "pipeline/render/mesh.h"

#include <algorithm>
#include <map>
#include <string>

#include <Eigen/Geometry>

#include "proto/error.h"

namespace p3d::render {

void validate_mesh(const Mesh& mesh) {
  const Eigen::Index n = mesh.vertices.rows();
  if (n == 0 || mesh.faces.rows() == 0) {
    throw Error(ErrorCode::kInvalidArgument, "mesh: no vertices or no faces");
  }
  if (mesh.uv.rows() != n) {
    throw Error(ErrorCode::kInvalidArgument, "mesh: " + std::to_string(mesh.uv.rows()) +
                                                 " texture coordinates for " + std::to_string(n) +
                                                 " vertices");
  }
  if (mesh.faces.minCoeff() < 0 || mesh.faces.maxCoeff() >= n) {
    throw Error(ErrorCode::kInvalidArgument, "mesh: face index out of range");
  }
  if (!mesh.vertices.allFinite() || !mesh.uv.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "mesh: non-finite vertex or texture coordinate");
  }
}

namespace {

// Unnormalised face normals: their length is twice the face area.
Vertices face_cross_products(const Mesh& mesh) {
  Vertices cross(mesh.faces.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    const Eigen::Vector3d a = mesh.vertices.row(mesh.faces(f, 0));
    const Eigen::Vector3d b = mesh.vertices.row(mesh.faces(f, 1));
    const Eigen::Vector3d c = mesh.vertices.row(mesh.faces(f, 2));
    cross.row(f) = (b - a).cross(c - a).transpose();
  }
  return cross;
}

void normalize_rows(Vertices& rows) {
  for (Eigen::Index i = 0; i < rows.rows(); ++i) {
    const double norm = rows.row(i).norm();
    if (norm > 0) rows.row(i) /= norm;
  }
}

}  // namespace

Vertices face_normals(const Mesh& mesh) {
  Vertices normals = face_cross_products(mesh);
  normalize_rows(normals);
  return normals;
}

Vertices vertex_normals(const Mesh& mesh) {
  const Vertices cross = face_cross_products(mesh);
  Vertices normals = Vertices::Zero(mesh.vertices.rows(), 3);
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) normals.row(mesh.faces(f, k)) += cross.row(f);
  }
  normalize_rows(normals);
  return normals;
}

std::vector<std::array<int, 2>> boundary_edges(const Faces& faces) {
  std::map<std::array<int, 2>, int> count;
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int a = faces(f, k), b = faces(f, (k + 1) % 3);
      ++count[{std::min(a, b), std::max(a, b)}];
    }
  }
  std::vector<std::array<int, 2>> edges;
  for (const auto& [edge, n] : count) {
    if (n == 1) edges.push_back(edge);
  }
  return edges;
}

std::vector<int> boundary_vertices(const Faces& faces, Eigen::Index vertex_count) {
  std::vector<char> on_boundary(static_cast<size_t>(vertex_count), 0);
  for (const auto& [a, b] : boundary_edges(faces)) on_boundary.at(a) = on_boundary.at(b) = 1;
  std::vector<int> out;
  for (Eigen::Index v = 0; v < vertex_count; ++v) {
    if (on_boundary[v]) out.push_back(static_cast<int>(v));
  }
  return out;
}

}  // namespace p3d::render
