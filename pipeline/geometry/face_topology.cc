#include "pipeline/geometry/face_topology.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "pipeline/core/assets.h"
#include "proto/error.h"

namespace p3d::geometry {
namespace {

[[noreturn]] void bad_asset(const std::string& what) {
  throw Error(ErrorCode::kAssetMissing, "facemesh_coords asset: " + what);
}

using Triplets = std::vector<Eigen::Triplet<double>>;

struct EdgeInfo {
  int index = 0;
  int opposite[2] = {-1, -1};
  int count = 0;
};

// One round of Loop subdivision as two sparse maps from coarse to fine vertices.
struct Round {
  render::Faces faces;
  Eigen::SparseMatrix<double> positions, texcoords;
};

Round subdivide_once(const render::Faces& faces, int n) {
  std::map<std::pair<int, int>, EdgeInfo> edges;
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int a = faces(f, k), b = faces(f, (k + 1) % 3), c = faces(f, (k + 2) % 3);
      EdgeInfo& e = edges[{std::min(a, b), std::max(a, b)}];
      if (e.count < 2) e.opposite[e.count] = c;
      ++e.count;
    }
  }
  std::vector<std::vector<int>> neighbours(n), boundary_neighbours(n);
  int next = n;
  for (auto& [key, e] : edges) {
    if (e.count > 2) bad_asset("non-manifold edge in the triangulation");
    e.index = next++;
    neighbours[key.first].push_back(key.second);
    neighbours[key.second].push_back(key.first);
    if (e.count == 1) {
      boundary_neighbours[key.first].push_back(key.second);
      boundary_neighbours[key.second].push_back(key.first);
    }
  }
  const int fine = next;
  Triplets pos, tex;
  for (int v = 0; v < n; ++v) {
    tex.emplace_back(v, v, 1.0);
    if (!boundary_neighbours[v].empty()) {
      // Boundary curve: cubic B-spline rule along the boundary only.
      pos.emplace_back(v, v, 0.75);
      for (int b : boundary_neighbours[v]) {
        pos.emplace_back(v, b, 0.25 / boundary_neighbours[v].size());
      }
    } else if (neighbours[v].empty()) {
      pos.emplace_back(v, v, 1.0);
    } else {
      const double k = static_cast<double>(neighbours[v].size());
      const double t = 0.375 + 0.25 * std::cos(2.0 * M_PI / k);
      const double beta = (0.625 - t * t) / k;
      pos.emplace_back(v, v, 1.0 - k * beta);
      for (int b : neighbours[v]) pos.emplace_back(v, b, beta);
    }
  }
  for (const auto& [key, e] : edges) {
    tex.emplace_back(e.index, key.first, 0.5);
    tex.emplace_back(e.index, key.second, 0.5);
    if (e.count == 1) {
      pos.emplace_back(e.index, key.first, 0.5);
      pos.emplace_back(e.index, key.second, 0.5);
    } else {
      pos.emplace_back(e.index, key.first, 0.375);
      pos.emplace_back(e.index, key.second, 0.375);
      pos.emplace_back(e.index, e.opposite[0], 0.125);
      pos.emplace_back(e.index, e.opposite[1], 0.125);
    }
  }
  Round round;
  round.positions.resize(fine, n);
  round.positions.setFromTriplets(pos.begin(), pos.end());
  round.texcoords.resize(fine, n);
  round.texcoords.setFromTriplets(tex.begin(), tex.end());
  round.faces.resize(4 * faces.rows(), 3);
  auto mid = [&](int a, int b) { return edges.at({std::min(a, b), std::max(a, b)}).index; };
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const int a = faces(f, 0), b = faces(f, 1), c = faces(f, 2);
    const int ab = mid(a, b), bc = mid(b, c), ca = mid(c, a);
    round.faces.row(4 * f + 0) << a, ab, ca;
    round.faces.row(4 * f + 1) << b, bc, ab;
    round.faces.row(4 * f + 2) << c, ca, bc;
    round.faces.row(4 * f + 3) << ab, bc, ca;
  }
  return round;
}

// Ear-clipping triangulation of a hole, in the UV layout, wound like the asset's faces
// (negative signed area with v down). `polygon` runs against the hole's boundary edges.
void fill_polygon(std::vector<int> polygon, const render::TexCoords& uv,
                  std::vector<std::array<int, 3>>& out) {
  auto cross = [&](int a, int b, int c) {
    return (uv(b, 0) - uv(a, 0)) * (uv(c, 1) - uv(a, 1)) -
           (uv(b, 1) - uv(a, 1)) * (uv(c, 0) - uv(a, 0));
  };
  while (polygon.size() >= 3) {
    const size_t n = polygon.size();
    size_t ear = 0;  // when no clean ear exists (degenerate layout), clip the first corner
    for (size_t i = 0; i < n; ++i) {
      const int a = polygon[(i + n - 1) % n], b = polygon[i], c = polygon[(i + 1) % n];
      if (cross(a, b, c) >= 0) continue;
      bool empty = true;
      for (int p : polygon) {
        if (p == a || p == b || p == c) continue;
        if (cross(a, b, p) < 0 && cross(b, c, p) < 0 && cross(c, a, p) < 0) empty = false;
      }
      if (empty) {
        ear = i;
        break;
      }
    }
    out.push_back({polygon[(ear + n - 1) % n], polygon[ear], polygon[(ear + 1) % n]});
    polygon.erase(polygon.begin() + static_cast<std::ptrdiff_t>(ear));
  }
}

// The asset leaves the mouth open (the inner-lip contour is a hole); when the translated
// landmarks part the lips that hole would show the background. Every boundary loop but the
// longest (the face's outline) is filled.
render::Faces close_inner_holes(const render::Faces& faces, const render::TexCoords& uv) {
  std::map<std::pair<int, int>, int> directed;
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) ++directed[{faces(f, k), faces(f, (k + 1) % 3)}];
  }
  std::map<int, int> next;  // boundary edges a -> b: (b, a) belongs to no face
  for (const auto& [edge, count] : directed) {
    if (!directed.count({edge.second, edge.first})) next[edge.first] = edge.second;
  }
  std::vector<std::vector<int>> loops;
  std::set<int> visited;
  for (const auto& [start, unused] : next) {
    if (visited.count(start)) continue;
    std::vector<int> loop;
    for (int v = start; !visited.count(v);) {
      visited.insert(v);
      loop.push_back(v);
      const auto it = next.find(v);
      if (it == next.end()) bad_asset("open boundary chain in the triangulation");
      v = it->second;
    }
    loops.push_back(std::move(loop));
  }
  if (loops.size() < 2) return faces;
  std::sort(loops.begin(), loops.end(),
            [](const auto& a, const auto& b) { return a.size() > b.size(); });
  std::vector<std::array<int, 3>> added;
  for (size_t l = 1; l < loops.size(); ++l) {
    fill_polygon(std::vector<int>(loops[l].rbegin(), loops[l].rend()), uv, added);
  }
  render::Faces out(faces.rows() + static_cast<Eigen::Index>(added.size()), 3);
  out.topRows(faces.rows()) = faces;
  for (size_t i = 0; i < added.size(); ++i) {
    out.row(faces.rows() + static_cast<Eigen::Index>(i)) << added[i][0], added[i][1], added[i][2];
  }
  return out;
}

}  // namespace

FaceTopology load_face_topology() {
  const std::filesystem::path path = core::asset_path("facemesh_coords");
  std::ifstream in(path);
  nlohmann::json json;
  try {
    in >> json;
  } catch (const nlohmann::json::exception& e) {
    bad_asset(std::string("not JSON: ") + e.what());
  }
  const auto& tri = json.value("tri468", nlohmann::json::array());
  const auto& uv = json.value("uv468", nlohmann::json::array());
  const auto& vtx = json.value("vtx68", nlohmann::json::array());
  if (tri.size() % 3 != 0 || tri.empty() || uv.size() != kFaceMeshPoints ||
      vtx.size() != kLandmarks) {
    bad_asset("expected tri468 (3 x faces), 468 uv468 and 68 vtx68 entries");
  }
  FaceTopology topology;
  topology.faces.resize(static_cast<Eigen::Index>(tri.size() / 3), 3);
  for (size_t f = 0; f < tri.size() / 3; ++f) {
    // The asset's winding already gives normals towards the camera (mesh.h).
    topology.faces.row(f) << tri[3 * f].get<int>(), tri[3 * f + 1].get<int>(),
        tri[3 * f + 2].get<int>();
  }
  if (topology.faces.minCoeff() < 0 || topology.faces.maxCoeff() >= kFaceMeshPoints) {
    bad_asset("triangle index out of range");
  }
  topology.uv.resize(kFaceMeshPoints, 2);
  for (int i = 0; i < kFaceMeshPoints; ++i) {
    topology.uv(i, 0) = uv[i].at(0).get<double>();
    topology.uv(i, 1) = uv[i].at(1).get<double>();
  }
  const Eigen::Index asset_faces = topology.faces.rows();
  topology.faces = close_inner_holes(topology.faces, topology.uv);
  topology.mouth_fill = topology.faces.bottomRows(topology.faces.rows() - asset_faces);
  for (int i = 0; i < kLandmarks; ++i) {
    topology.vtx68[i] = vtx[i].get<int>();
    if (topology.vtx68[i] < 0 || topology.vtx68[i] >= kFaceMeshPoints) {
      bad_asset("vtx68 index out of range");
    }
  }
  return topology;
}

Subdivision subdivide(const render::Faces& faces, int coarse_vertices, int rounds) {
  if (rounds < 0 || rounds > 4) {
    throw Error(ErrorCode::kInvalidArgument, "subdivide: rounds must be in [0, 4]");
  }
  Subdivision out;
  out.coarse_vertices = coarse_vertices;
  out.faces = faces;
  Eigen::SparseMatrix<double> identity(coarse_vertices, coarse_vertices);
  identity.setIdentity();
  out.positions = identity;
  out.texcoords = identity;
  for (int r = 0; r < rounds; ++r) {
    Round round = subdivide_once(out.faces, static_cast<int>(out.positions.rows()));
    out.positions = (round.positions * out.positions).pruned();
    out.texcoords = (round.texcoords * out.texcoords).pruned();
    out.faces = std::move(round.faces);
  }
  return out;
}

render::Mesh dense_face_mesh(const Subdivision& subdivision, const render::TexCoords& coarse_uv,
                             const render::Vertices& points) {
  if (points.rows() != subdivision.coarse_vertices ||
      coarse_uv.rows() != subdivision.coarse_vertices) {
    throw Error(ErrorCode::kInvalidArgument, "face mesh: expected " +
                                                 std::to_string(subdivision.coarse_vertices) +
                                                 " points, got " + std::to_string(points.rows()));
  }
  if (!points.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "face mesh: non-finite point");
  }
  render::Mesh mesh;
  mesh.vertices = subdivision.positions * points;
  mesh.uv = subdivision.texcoords * coarse_uv;
  mesh.faces = subdivision.faces;
  return mesh;
}

}  // namespace p3d::geometry
