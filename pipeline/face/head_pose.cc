#include "pipeline/face/head_pose.h"

#include <array>
#include <cmath>
#include <fstream>
#include <string>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include "pipeline/core/assets.h"
#include "proto/error.h"

namespace p3d::face {
namespace {

constexpr double kDeg = M_PI / 180.0;

CanonicalHead load_canonical_head() {
  const std::filesystem::path path = core::asset_path("face_geometry");
  const auto bad = [&](const std::string& why) {
    return Error(ErrorCode::kAssetMissing,
                 path.string() + ": " + why + "; run deploy/install_assets.sh again");
  };
  CanonicalHead head;
  try {
    std::ifstream in(path);
    const nlohmann::json json = nlohmann::json::parse(in);
    for (const auto& v : json.at("vertices")) head.points.push_back({v.at(0), v.at(1), v.at(2)});
    head.weights.assign(head.points.size(), 0.0);
    for (const auto& w : json.at("procrustes_weights")) {
      const int id = w.at(0).get<int>();
      if (id < 0 || id >= static_cast<int>(head.points.size())) throw bad("weight index range");
      head.weights[id] = w.at(1).get<double>();
    }
  } catch (const nlohmann::json::exception& e) {
    throw bad(std::string("unexpected layout (") + e.what() + ")");
  }
  double total = 0;
  for (double w : head.weights) total += w;
  if (head.points.size() != 468 || !(total > 0)) throw bad("expected 468 points and weights");
  return head;
}

Eigen::Vector3d vec(const Point3& p) {
  return {p[0], p[1], p[2]};
}

}  // namespace

Eigen::Matrix3d head_rotation(double yaw_deg, double pitch_deg, double roll_deg) {
  return (Eigen::AngleAxisd(roll_deg * kDeg, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(-pitch_deg * kDeg, Eigen::Vector3d::UnitX()) *
          Eigen::AngleAxisd(-yaw_deg * kDeg, Eigen::Vector3d::UnitY()))
      .toRotationMatrix();
}

const CanonicalHead& canonical_head() {
  static const CanonicalHead head = load_canonical_head();
  return head;
}

namespace {

// Weighted orthogonal Procrustes with scale (Umeyama) of the canonical head onto the mesh's 3D
// points: rotation, scale and both weighted centroids.
struct Similarity {
  Eigen::Matrix3d rotation;
  double scale = 1;
  Eigen::Vector3d mesh_centre, head_centre;
};

Similarity fit_3d(const Mesh468& mesh, const CanonicalHead& head) {
  double total = 0;
  Similarity s;
  s.mesh_centre.setZero();
  s.head_centre.setZero();
  for (size_t i = 0; i < mesh.size(); ++i) {
    const double w = head.weights[i];
    if (w == 0) continue;
    if (!std::isfinite(mesh[i][0]) || !std::isfinite(mesh[i][1]) || !std::isfinite(mesh[i][2])) {
      throw Error(ErrorCode::kInvalidArgument, "head pose: non-finite mesh point");
    }
    total += w;
    s.head_centre += w * vec(head.points[i]);
    s.mesh_centre += w * vec(mesh[i]);
  }
  s.head_centre /= total;
  s.mesh_centre /= total;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double var = 0;
  for (size_t i = 0; i < mesh.size(); ++i) {
    const double w = head.weights[i] / total;
    if (w == 0) continue;
    const Eigen::Vector3d c = vec(head.points[i]) - s.head_centre;
    cov += w * (vec(mesh[i]) - s.mesh_centre) * c.transpose();
    var += w * c.squaredNorm();
  }
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d sign(1, 1, 1);
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) sign.z() = -1;
  s.rotation = svd.matrixU() * sign.asDiagonal() * svd.matrixV().transpose();
  s.scale = svd.singularValues().dot(sign) / var;
  if (!(s.scale > 1e-9) || !s.rotation.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "head pose: degenerate face mesh");
  }
  return s;
}

}  // namespace

HeadPose estimate_head_pose(const Mesh468& mesh) {
  const CanonicalHead& head = canonical_head();
  if (mesh.size() != head.points.size()) {
    throw Error(ErrorCode::kInvalidArgument, "head pose: expected a 468-point face mesh, got " +
                                                 std::to_string(mesh.size()) + " points");
  }
  const Similarity fit = fit_3d(mesh, head);
  HeadPose pose;
  pose.rotation = fit.rotation;
  pose.scale = fit.scale;
  pose.centre = fit.mesh_centre;
  double residual = 0, total = 0;
  for (size_t i = 0; i < mesh.size(); ++i) {
    const double w = head.weights[i];
    if (w == 0) continue;
    const Eigen::Vector3d fitted =
        fit.scale * fit.rotation * (vec(head.points[i]) - fit.head_centre) + fit.mesh_centre;
    residual += w * (fitted - vec(mesh[i])).squaredNorm();
    total += w;
  }
  pose.rms_px = std::sqrt(residual / total);
  set_angles(pose);
  return pose;
}

void set_angles(HeadPose& pose) {
  // rotation = Rz(roll) Rx(a) Ry(b) with a = -pitch, b = -yaw: its last row is Rx(a) Ry(b)'s,
  // (-cos a sin b, sin a, cos a cos b).
  const Eigen::Matrix3d& r = pose.rotation;
  const double a = std::asin(std::clamp(r(2, 1), -1.0, 1.0));
  const double b = std::atan2(-r(2, 0), r(2, 2));
  const Eigen::Matrix3d z = r * (Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()) *
                                 Eigen::AngleAxisd(b, Eigen::Vector3d::UnitY()))
                                    .toRotationMatrix()
                                    .transpose();
  pose.pitch_deg = -a / kDeg;
  pose.yaw_deg = -b / kDeg;
  pose.roll_deg = std::atan2(z(1, 0), z(0, 0)) / kDeg;
}

Mesh468 frontalize(const Mesh468& mesh, const HeadPose& pose) {
  Mesh468 out(mesh.size());
  const Eigen::Matrix3d back = pose.rotation.transpose();
  for (size_t i = 0; i < mesh.size(); ++i) {
    const Eigen::Vector3d p = back * (vec(mesh[i]) - pose.centre) + pose.centre;
    out[i] = {p.x(), p.y(), p.z()};
  }
  return out;
}

Landmarks68 unfrontalize_displacement(const Landmarks68& origin, const Landmarks68& from,
                                      const Landmarks68& to, const HeadPose& pose) {
  Landmarks68 out(origin.size());
  for (size_t i = 0; i < origin.size(); ++i) {
    const Eigen::Vector3d d(to[i][0] - from[i][0], to[i][1] - from[i][1], 0.0);
    const Eigen::Vector3d turned = pose.rotation * d;
    out[i] = {origin[i][0] + turned.x(), origin[i][1] + turned.y()};
  }
  return out;
}

nlohmann::json head_pose_json(const HeadPose& pose) {
  return {{"yaw_deg", pose.yaw_deg},
          {"pitch_deg", pose.pitch_deg},
          {"roll_deg", pose.roll_deg},
          {"scale", pose.scale},
          {"rms_px", pose.rms_px}};
}

}  // namespace p3d::face
