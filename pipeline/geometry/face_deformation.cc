#include "pipeline/geometry/face_deformation.h"

#include <cmath>
#include <limits>
#include <set>
#include <string>

#include "pipeline/render/mesh.h"
#include "proto/error.h"

namespace p3d::geometry {
namespace {

void check_landmarks(const Landmarks68& points, const char* what) {
  if (points.size() != kLandmarks) {
    throw Error(ErrorCode::kInvalidArgument, std::string(what) + " landmarks: expected 68, got " +
                                                 std::to_string(points.size()));
  }
  for (const auto& p : points) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1])) {
      throw Error(ErrorCode::kInvalidArgument, std::string(what) + " landmarks: non-finite point");
    }
  }
}

}  // namespace

LandmarkVertices landmark_vertices(const render::Mesh& dense,
                                   const std::array<int, kLandmarks>& vtx68,
                                   const Landmarks68& content) {
  check_landmarks(content, "content");
  LandmarkVertices ids = vtx68;
  const auto n = static_cast<int>(dense.vertices.rows());
  const render::Vertices normals = render::vertex_normals(dense);
  std::vector<char> outline(n, 0);
  for (int v : render::boundary_vertices(dense.faces, n)) outline[v] = 1;
  for (int v = 0; v < n; ++v) {
    if (std::abs(normals(v, 2)) < 0.35) outline[v] = 1;
  }
  // Only the rim of the layout can carry the jaw (the nose's flanks graze the view too).
  for (int v = 0; v < n; ++v) {
    const double du = dense.uv(v, 0) - 0.5, dv = dense.uv(v, 1) - 0.55;
    if (du * du + dv * dv < 0.25 * 0.25) outline[v] = 0;
  }
  const double face_width = std::abs(content[16][0] - content[0][0]);
  const double reach = 0.1 * face_width;
  std::set<int> used;
  for (int i = 0; i < kJawPoints; ++i) {
    double best = std::numeric_limits<double>::infinity();
    int best_v = -1;
    for (int v = 0; v < n; ++v) {
      if (!outline[v]) continue;
      const double dx = dense.vertices(v, 0) - content[i][0];
      const double dy = dense.vertices(v, 1) - content[i][1];
      const double d = dx * dx + dy * dy;
      if (d < best) {
        best = d;
        best_v = v;
      }
    }
    if (best_v >= 0 && std::sqrt(best) <= reach && !used.count(best_v)) ids[i] = best_v;
    used.insert(ids[i]);
  }
  // A silhouette vertex could coincide with an inner landmark's: keep the ids distinct.
  for (int i = 0; i < kJawPoints; ++i) {
    for (int j = kJawPoints; j < kLandmarks; ++j) {
      if (ids[i] == ids[j]) ids[i] = vtx68[i];
    }
  }
  return ids;
}

double depth_ratio(const Landmarks68& content, const Landmarks68& translated) {
  check_landmarks(content, "content");
  check_landmarks(translated, "translated");
  const double cw = content[16][0] - content[0][0], ch = content[19][1] - content[8][1];
  if (std::abs(cw) < 1e-6 || std::abs(ch) < 1e-6) {
    throw Error(ErrorCode::kInvalidArgument, "content landmarks: degenerate face size");
  }
  const double w = (translated[16][0] - translated[0][0]) / cw;
  const double h = (translated[19][1] - translated[8][1]) / ch;
  return std::sqrt((w * w + h * h) / 2.0);
}

render::Vertices landmark_targets(const render::Mesh& dense, const LandmarkVertices& ids,
                                  const Landmarks68& content, const Landmarks68& translated) {
  const double ratio = depth_ratio(content, translated);
  const double mean_z = dense.vertices.col(2).mean();
  render::Vertices targets(kLandmarks, 3);
  for (int i = 0; i < kLandmarks; ++i) {
    const auto v = dense.vertices.row(ids[i]);
    targets(i, 0) = v(0) + translated[i][0] - content[i][0];
    targets(i, 1) = v(1) + translated[i][1] - content[i][1];
    targets(i, 2) = mean_z + (v(2) - mean_z) * ratio;
  }
  return targets;
}

double landmark_residual(const render::Vertices& vertices, const LandmarkVertices& ids,
                         const render::Vertices& targets) {
  double worst = 0;
  for (int i = 0; i < kLandmarks; ++i) {
    worst = std::max(worst, (vertices.row(ids[i]).head<2>() - targets.row(i).head<2>()).norm());
  }
  return worst;
}

}  // namespace p3d::geometry
