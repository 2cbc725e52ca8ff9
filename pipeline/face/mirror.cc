#include "pipeline/face/mirror.h"

#include <cmath>
#include <limits>

#include <opencv2/core.hpp>

#include "proto/error.h"

namespace p3d::face {

const std::array<int, 68>& landmark_mirror_table() {
  static const std::array<int, 68> table = [] {
    std::array<int, 68> t{};
    for (int i = 0; i < 68; ++i) t[i] = i;
    auto pair = [&t](int a, int b) {
      t[a] = b;
      t[b] = a;
    };
    for (int i = 0; i < 8; ++i) pair(i, 16 - i);       // jaw, 8 is the chin
    for (int i = 0; i < 5; ++i) pair(17 + i, 26 - i);  // brows
    pair(31, 35);                                      // nostrils; 27-30 and 33 on the axis
    pair(32, 34);
    pair(36, 45);  // eyes: outer corner, upper lid, inner corner, lower lid
    pair(37, 44);
    pair(38, 43);
    pair(39, 42);
    pair(40, 47);
    pair(41, 46);
    pair(48, 54);  // outer lip; 51 and 57 on the axis
    pair(49, 53);
    pair(50, 52);
    pair(55, 59);
    pair(56, 58);
    pair(60, 64);  // inner lip; 62 and 66 on the axis
    pair(61, 63);
    pair(65, 67);
    return t;
  }();
  return table;
}

std::vector<int> uv_mirror_table(const std::vector<std::array<double, 2>>& uv) {
  std::vector<int> table(uv.size());
  for (size_t i = 0; i < uv.size(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < uv.size(); ++j) {
      const double du = 1.0 - uv[i][0] - uv[j][0], dv = uv[i][1] - uv[j][1];
      if (du * du + dv * dv < best) best = du * du + dv * dv, table[i] = static_cast<int>(j);
    }
  }
  return table;
}

const std::vector<int>& mesh_mirror_table() {
  static const std::vector<int> table = uv_mirror_table(load_canonical_mesh().uv);
  return table;
}

Landmarks68 mirror_landmarks(const Landmarks68& points, double axis) {
  if (points.size() != 68) {
    throw Error(ErrorCode::kInvalidArgument, "mirror: expected 68 landmarks");
  }
  const auto& table = landmark_mirror_table();
  Landmarks68 out(68);
  for (int i = 0; i < 68; ++i) out[table[i]] = {axis - points[i][0], points[i][1]};
  return out;
}

Mesh468 mirror_mesh(const Mesh468& mesh, double axis) {
  const auto& table = mesh_mirror_table();
  if (mesh.size() != table.size()) {
    throw Error(ErrorCode::kInvalidArgument, "mirror: expected a 468-point face mesh");
  }
  Mesh468 out(mesh.size());
  for (size_t i = 0; i < mesh.size(); ++i)
    out[table[i]] = {axis - mesh[i][0], mesh[i][1], mesh[i][2]};
  return out;
}

FaceResult analyze_with_mirror(const FaceAnalyzer& analyzer, const cv::Mat& bgr,
                               const FaceOptions& options) {
  FaceOptions own = options;
  own.with_mesh = true;
  return analyze_with_mirror(analyzer, bgr, own, analyzer.analyze(bgr, own));
}

FaceResult analyze_with_mirror(const FaceAnalyzer& analyzer, const cv::Mat& bgr,
                               const FaceOptions& options, FaceResult result) {
  if (result.face.mesh468.empty()) {
    throw Error(ErrorCode::kInternal, "analyze_with_mirror: the analysis has no face mesh");
  }
  FaceOptions own = options;
  own.with_mesh = true;
  const double axis = bgr.cols - 1.0;
  cv::Mat flipped;
  cv::flip(bgr, flipped, 1);
  FaceOptions other = own;
  if (options.landmarks) other.landmarks = mirror_landmarks(*options.landmarks, axis);
  if (options.box) other.box->x = bgr.cols - options.box->x - options.box->width;
  FaceResult seen;
  try {
    seen = analyzer.analyze(flipped, other);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kNoFace) throw;
    return result;
  }
  // with_mesh: every path of analyze gives the mesh.
  Face& face = result.face;
  const Landmarks68 back = mirror_landmarks(seen.face.landmarks68, axis);
  const Mesh468 mesh_back = mirror_mesh(seen.face.mesh468, axis);
  // The same face? Its eye centres within a third of the eye distance. If not, one of the two
  // detections missed it: the larger face wins, as in analyze, whichever image showed it.
  const Landmarks68 seen_here = face.landmarks68;
  const double eyes =
      std::hypot(seen_here[45][0] - seen_here[36][0], seen_here[45][1] - seen_here[36][1]);
  const double shift = std::hypot(seen_here[36][0] + seen_here[45][0] - back[36][0] - back[45][0],
                                  seen_here[36][1] + seen_here[45][1] - back[36][1] - back[45][1]) /
                       2;
  if (!(shift < eyes / 3)) {
    if (seen.face.box.width * seen.face.box.height <= face.box.width * face.box.height) {
      return result;
    }
    seen.face.landmarks68 = back;
    seen.face.mesh468 = mesh_back;
    seen.face.box.x = bgr.cols - seen.face.box.x - seen.face.box.width;
    seen.face.detector += "+mirror-only";
    return seen;
  }
  for (int i = 0; i < 68; ++i) {
    for (int k = 0; k < 2; ++k) face.landmarks68[i][k] = 0.5 * (seen_here[i][k] + back[i][k]);
  }
  for (size_t i = 0; i < face.mesh468.size(); ++i) {
    for (int k = 0; k < 3; ++k) face.mesh468[i][k] = 0.5 * (face.mesh468[i][k] + mesh_back[i][k]);
  }
  face.detector += "+mirror";
  result.timings.detection_ms += seen.timings.detection_ms;
  result.timings.landmarks_ms += seen.timings.landmarks_ms;
  result.timings.mesh_ms += seen.timings.mesh_ms;
  return result;
}

}  // namespace p3d::face
