#include "pipeline/reenactment/motion.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>
#include <numeric>

#include <Eigen/SVD>
#include <Eigen/SparseLU>

#include "pipeline/core/correlation.h"
#include "pipeline/geometry/face_topology.h"
#include "proto/error.h"

namespace p3d::reenactment {
namespace {

using nlohmann::json;
constexpr int kPoints = geometry::kFaceMeshPoints;

// The subdivision of the face mesh, and the factorised rows of its 468 original vertices.
// Loop subdivision moves each original vertex towards its neighbours, and the eyes and the
// mouth are filled with triangles (face_topology.h), so a lid or a lip is pulled towards the
// one across: a displacement carried through the subdivision as it is opened the stylized
// mouth and eyes about half as far as the video's (a shared clip's mouth moved 0.017 of the
// eye-corner distance against 0.036). Solving for the control displacement that moves the
// original vertices exactly as asked keeps the openings, and the new vertices stay smooth.
struct DenseTransfer {
  geometry::Subdivision subdivision;
  Eigen::SparseLU<Eigen::SparseMatrix<double>> originals;
};

const DenseTransfer& dense_transfer(int rounds) {
  static const geometry::FaceTopology topology = geometry::load_face_topology();
  static std::map<int, std::unique_ptr<DenseTransfer>> cache;
  static std::mutex mutex;
  std::lock_guard<std::mutex> lock(mutex);
  auto found = cache.find(rounds);
  if (found == cache.end()) {
    auto transfer = std::make_unique<DenseTransfer>();
    transfer->subdivision = geometry::subdivide(topology.faces, kPoints, rounds);
    const Eigen::SparseMatrix<double> originals = transfer->subdivision.positions.topRows(kPoints);
    transfer->originals.compute(originals);
    if (transfer->originals.info() != Eigen::Success) {
      throw Error(ErrorCode::kInternal, "reenactment: the subdivision cannot be inverted");
    }
    found = cache.emplace(rounds, std::move(transfer)).first;
  }
  return *found->second;
}

Eigen::VectorXd flat(const face::Mesh468& shape) {
  Eigen::VectorXd v(3 * shape.size());
  for (size_t i = 0; i < shape.size(); ++i) {
    for (int k = 0; k < 3; ++k) v(3 * i + k) = shape[i][k];
  }
  return v;
}

// A displacement of the 468 points (3 * 468, pixels) on the dense stylized mesh: the original
// vertices move by it exactly (DenseTransfer), each dense vertex scaled by its local stretch.
render::Vertices to_dense(const Eigen::VectorXd& coarse, const DenseTransfer& transfer,
                          const Eigen::VectorXd& stretch) {
  const Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>> points(
      coarse.data(), kPoints, 3);
  const Eigen::MatrixXd control = transfer.originals.solve(Eigen::MatrixXd(points));
  render::Vertices dense = transfer.subdivision.positions * control;
  for (Eigen::Index v = 0; v < dense.rows(); ++v) dense.row(v) *= stretch(v);
  return dense;
}

// How much the stylization stretched the face around each vertex: the square root of the
// area ratio, stylized over rest, of the face mesh's triangles near it, weighted by a Gaussian
// of their distance, kept within [0.5, 2]. Its width is a facial feature's: a vertex's own
// triangles alone read thinner lips as a smaller face, and a lower lip scaled by 0.67 below
// a chin scaled by 0.94 lagged its jaw and kept the mouth nearly shut.
Eigen::VectorXd local_stretch(const Rig& rig) {
  static const geometry::FaceTopology topology = geometry::load_face_topology();
  const render::Faces& faces = topology.faces;  // over the 468 originals, the first vertices
  const auto area = [&](const render::Vertices& v, Eigen::Index f) {
    const auto a = v.row(faces(f, 0)), b = v.row(faces(f, 1)), c = v.row(faces(f, 2));
    return 0.5 * (b - a).cross(c - a).norm();
  };
  Eigen::VectorXd styled(faces.rows()), rest(faces.rows());
  render::Vertices centres(faces.rows(), 3);
  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    styled(f) = area(rig.mesh.vertices, f);
    rest(f) = area(rig.rest, f);
    centres.row(f) =
        (rig.rest.row(faces(f, 0)) + rig.rest.row(faces(f, 1)) + rig.rest.row(faces(f, 2))) / 3;
  }
  const double width = (rig.rest.row(33) - rig.rest.row(263)).norm();
  const double sigma = 0.25 * width;  // about half a mouth's width
  const Eigen::Index n = rig.mesh.vertices.rows();
  Eigen::VectorXd stretch(n);
  for (Eigen::Index v = 0; v < n; ++v) {
    const Eigen::ArrayXd w =
        (-(centres.rowwise() - rig.rest.row(v)).rowwise().squaredNorm().array() /
         (2 * sigma * sigma))
            .exp();
    const double r = (w * rest.array()).sum();
    stretch(v) = r > 0 ? std::clamp(std::sqrt((w * styled.array()).sum() / r), 0.5, 2.0) : 1.0;
  }
  return stretch;
}

json vertices_json(const render::Vertices& v) {
  json out = json::array();
  for (Eigen::Index i = 0; i < v.rows(); ++i) {
    for (int k = 0; k < 3; ++k) out.push_back(std::round(v(i, k) * 1e4) / 1e4);
  }
  return out;
}

render::Vertices vertices_from_json(const json& values, Eigen::Index rows) {
  if (!values.is_array() || static_cast<Eigen::Index>(values.size()) != 3 * rows) {
    throw Error(ErrorCode::kInvalidArgument, "rig: vertex array of the wrong size");
  }
  render::Vertices v(rows, 3);
  for (Eigen::Index i = 0; i < rows; ++i) {
    for (int k = 0; k < 3; ++k) v(i, k) = values[3 * i + k].get<double>();
  }
  return v;
}

}  // namespace

json rig_to_json(const Rig& rig) {
  return {{"version", 1},
          {"subdivisions", rig.subdivisions},
          {"pixels_per_cm", rig.pixels_per_cm},
          {"vertices", vertices_json(rig.mesh.vertices)},
          {"rest", vertices_json(rig.rest)}};
}

Rig rig_from_json(const json& j) {
  try {
    Rig rig;
    rig.subdivisions = j.at("subdivisions").get<int>();
    if (j.at("version").get<int>() != 1 || rig.subdivisions < 0 || rig.subdivisions > 3) {
      throw Error(ErrorCode::kInvalidArgument, "rig: unknown version or subdivisions");
    }
    rig.pixels_per_cm = j.at("pixels_per_cm").get<double>();
    if (!(rig.pixels_per_cm > 0)) throw Error(ErrorCode::kInvalidArgument, "rig: bad scale");
    static const geometry::FaceTopology topology = geometry::load_face_topology();
    const geometry::Subdivision& s = dense_transfer(rig.subdivisions).subdivision;
    rig.mesh.faces = s.faces;
    rig.mesh.uv = s.texcoords * topology.uv;
    rig.mesh.vertices = vertices_from_json(j.at("vertices"), s.positions.rows());
    rig.rest = vertices_from_json(j.at("rest"), s.positions.rows());
    render::validate_mesh(rig.mesh);
    return rig;
  } catch (const json::exception& e) {
    throw Error(ErrorCode::kInvalidArgument, std::string("rig: malformed (") + e.what() + ")");
  }
}

json Motion::summary() const {
  json names = json::array();
  for (const auto& t : targets) names.push_back(t.name);
  return {{"tracked_frames", frames.size()},
          {"neutral_missed_yaw_deg", neutral_missed_yaw_deg},
          {"basis_size", basis_size},
          {"morph_targets", names},
          {"residual_energy_curve", residual_curve},
          {"opening_error", {{"mouth", opening_errors[0]}, {"eyes", opening_errors[1]}}},
          {"mesh_follow_r", {{"mouth", mesh_follow_r[0]}, {"eyes", mesh_follow_r[1]}}},
          {"mesh_follow_gain", {{"mouth", mesh_follow_gain[0]}, {"eyes", mesh_follow_gain[1]}}},
          {"residual_rms_px", residual_rms_px}};
}

Motion build_motion(const Rig& rig, const DrivingTrack& track, const MotionOptions& options) {
  const DenseTransfer& transfer = dense_transfer(rig.subdivisions);
  if (transfer.subdivision.positions.rows() != rig.mesh.vertices.rows() ||
      rig.rest.rows() != rig.mesh.vertices.rows()) {
    throw Error(ErrorCode::kInvalidArgument, "reenactment: the rig's mesh is not the face mesh");
  }
  const auto& frames = track.tracked;
  const int t_count = static_cast<int>(frames.size());
  // Shapes and rotations averaged over neighbouring tracked frames: the tracker jitters by a
  // fraction of a pixel from frame to frame, which the eye sees on a still head. A point's
  // neighbours count by how little it moved to them (a Gaussian of `jitter_cm`; a shared clip's
  // points move by a median 0.3 mm a frame), so a blink or a word, which moves a lid or a lip by
  // millimetres in a frame, keeps its depth (averaged alike, a shared clip's eyes followed the
  // video with r 0.58, not 0.62).
  std::vector<Eigen::VectorXd> tracked(t_count), shapes(t_count);
  for (int t = 0; t < t_count; ++t) tracked[t] = flat(frames[t].shape);
  Motion motion;
  const double tau = options.jitter_cm;
  for (int t = 0; t < t_count; ++t) {
    const Eigen::VectorXd& own = tracked[t];
    Eigen::VectorXd sum = Eigen::VectorXd::Zero(3 * kPoints), weight = sum;
    Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();
    const Eigen::Quaterniond centre(frames[t].pose.rotation);
    int n = 0;
    for (int u = std::max(0, t - options.smoothing_radius);
         u <= std::min(t_count - 1, t + options.smoothing_radius); ++u) {
      if (std::abs(frames[u].index - frames[t].index) > options.smoothing_radius) continue;
      const Eigen::VectorXd& other = tracked[u];
      for (int i = 0; i < kPoints; ++i) {
        const double w =
            tau > 0 ? std::exp(-(other.segment<3>(3 * i) - own.segment<3>(3 * i)).squaredNorm() /
                               (tau * tau))
                    : 1.0;
        sum.segment<3>(3 * i) += w * other.segment<3>(3 * i);
        weight.segment<3>(3 * i).array() += w;
      }
      Eigen::Quaterniond q(frames[u].pose.rotation);
      if (q.dot(centre) < 0) q.coeffs() = -q.coeffs();
      q_sum += q.coeffs();
      ++n;
    }
    shapes[t] = sum.cwiseQuotient(weight);
    motion.rotations.push_back(Eigen::Quaterniond(Eigen::Vector4d(q_sum / n)).normalized());
  }
  // The neutral frame: the mouth most closed among the frames whose eyes are open at least as
  // much as the median's. The first frame is no neutral face in general (the man of one shared
  // clip starts mid-word, and every later frame then moved his closed-mouth result less).
  const auto shape_of = [&](int t) {
    face::Mesh468 m(kPoints);
    for (int i = 0; i < kPoints; ++i)
      m[i] = {shapes[t](3 * i), shapes[t](3 * i + 1), shapes[t](3 * i + 2)};
    return m;
  };
  int widest = 0, closest = 0;
  std::vector<double> mouth(t_count), eyes(t_count);
  for (int t = 0; t < t_count; ++t) {
    const face::Mesh468 m = shape_of(t);
    mouth[t] = mouth_opening(m);
    eyes[t] = eye_opening(m);
    if (mouth[t] > mouth[widest]) widest = t;
    if (eyes[t] < eyes[closest]) closest = t;
  }
  std::vector<double> sorted_eyes = eyes;
  std::nth_element(sorted_eyes.begin(), sorted_eyes.begin() + t_count / 2, sorted_eyes.end());
  const double median_eyes = sorted_eyes[t_count / 2];
  int neutral = -1;
  for (int t = 0; t < t_count; ++t) {
    if (eyes[t] >= median_eyes && (neutral < 0 || mouth[t] < mouth[neutral])) neutral = t;
  }
  motion.neutral = neutral;
  // Yaw and roll as the video shows them, pitch from the neutral frame's: the stylized head keeps
  // the photo's pitch (geometry::refine_head_pose), and the face mesh's pitch of a level head
  // is offset by 10 to 20 degrees.
  face::HeadPose neutral_pose;
  neutral_pose.rotation = motion.rotations[neutral].toRotationMatrix();
  face::set_angles(neutral_pose);
  for (int t = 0; t < t_count; ++t) {
    face::HeadPose p;
    p.rotation = motion.rotations[t].toRotationMatrix();
    face::set_angles(p);
    const double neutral_pitch = neutral_pose.pitch_deg;
    motion.rotations[t] =
        Eigen::Quaterniond(face::head_rotation(p.yaw_deg, p.pitch_deg - neutral_pitch, p.roll_deg));
  }
  for (int t = 0; t < t_count; ++t) {
    motion.frames.push_back(frames[t].index);
    motion.times.push_back(frames[t].index / track.fps);
  }
  // Displacements from the neutral frame, in the stylized head's pixels.
  Eigen::MatrixXd d(t_count, 3 * kPoints);
  for (int t = 0; t < t_count; ++t) {
    d.row(t) = ((shapes[t] - shapes[neutral]) * rig.pixels_per_cm).transpose();
  }
  // Uncentred PCA, so that weight 0 is the neutral face: D = U S V^T, frame t's weights U S.
  const Eigen::BDCSVD<Eigen::MatrixXd> svd(d, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Eigen::VectorXd sigma = svd.singularValues();
  const double total = sigma.squaredNorm();
  int k = 0;
  motion.residual_curve.push_back(1.0);
  double kept = 0;
  for (Eigen::Index i = 0; i < sigma.size() && i < options.max_basis; ++i) {
    kept += sigma(i) * sigma(i);
    motion.residual_curve.push_back(total > 0 ? 1.0 - kept / total : 0.0);
  }
  while (k < static_cast<int>(motion.residual_curve.size()) - 1 &&
         motion.residual_curve[k] > options.residual_energy) {
    ++k;
  }
  k = std::max(k, total > 0 ? 1 : 0);
  // Blinks and small mouth movements carry little of the motion's energy, so the energy rule
  // alone can drop them (a shared clip's eyes then followed the driver with r 0.62). The basis
  // grows on until it keeps the variation of both openings the clip is judged by.
  const auto variation = [&](const std::vector<double>& series) {
    const double mean = std::accumulate(series.begin(), series.end(), 0.0) / t_count;
    double sum = 0;
    for (double x : series) sum += (x - mean) * (x - mean);
    return sum;
  };
  const double mouth_variation = variation(mouth), eyes_variation = variation(eyes);
  // The motion the first k components keep, grown one component at a time.
  Eigen::MatrixXd kept_motion = Eigen::MatrixXd::Zero(t_count, 3 * kPoints);
  const auto keep_component = [&](int i) {
    kept_motion += sigma(i) * svd.matrixU().col(i) * svd.matrixV().col(i).transpose();
  };
  const face::Mesh468 neutral_shape = shape_of(neutral);
  const auto opening_errors = [&] {
    double mouth_miss = 0, eyes_miss = 0;
    for (int t = 0; t < t_count; ++t) {
      face::Mesh468 m = neutral_shape;
      for (int i = 0; i < kPoints; ++i) {
        for (int a = 0; a < 3; ++a) m[i][a] += kept_motion(t, 3 * i + a) / rig.pixels_per_cm;
      }
      mouth_miss += std::pow(mouth_opening(m) - mouth[t], 2);
      eyes_miss += std::pow(eye_opening(m) - eyes[t], 2);
    }
    return std::array<double, 2>{
        mouth_variation > 0 ? std::sqrt(mouth_miss / mouth_variation) : 0.0,
        eyes_variation > 0 ? std::sqrt(eyes_miss / eyes_variation) : 0.0};
  };
  const int max_rank = std::min<int>(options.max_basis, sigma.size());
  for (int i = 0; i < k; ++i) keep_component(i);
  motion.opening_errors = k > 0 ? opening_errors() : std::array<double, 2>{0, 0};
  while (k < max_rank &&
         std::max(motion.opening_errors[0], motion.opening_errors[1]) > options.opening_error) {
    keep_component(k++);
    motion.opening_errors = opening_errors();
  }
  const Eigen::VectorXd stretch = local_stretch(rig);
  Eigen::MatrixXd weights = svd.matrixU().leftCols(k) * sigma.head(k).asDiagonal();
  Eigen::MatrixXd basis = svd.matrixV().leftCols(k);
  for (int i = 0; i < k; ++i) {
    // Weights within [-1, 1], as viewers' sliders expect.
    const double peak = weights.col(i).cwiseAbs().maxCoeff();
    if (peak > 0) weights.col(i) /= peak, basis.col(i) *= peak;
    motion.targets.push_back(
        {"motion_" + std::to_string(i + 1), to_dense(basis.col(i), transfer, stretch)});
  }
  motion.basis_size = k;
  const Eigen::MatrixXd missed = d - weights * basis.transpose();
  motion.residual_rms_px = t_count ? std::sqrt(missed.squaredNorm() / (t_count * kPoints)) : 0.0;

  // Named expressions: the displacement of the frame where the mouth is widest open, and of the
  // one where the eyes are most closed, where the video shows one clearly.
  if (mouth[widest] - mouth[neutral] > 0.05) {
    motion.targets.push_back(
        {"mouth_open", to_dense(d.row(widest).transpose(), transfer, stretch)});
  }
  if (eyes[neutral] - eyes[closest] > 0.03) {
    motion.targets.push_back(
        {"eyes_closed", to_dense(d.row(closest).transpose(), transfer, stretch)});
  }
  for (int t = 0; t < t_count; ++t) {
    std::vector<double> w(motion.targets.size(), 0.0);
    for (int i = 0; i < k; ++i) w[i] = weights(t, i);
    motion.weights.push_back(std::move(w));
  }
  // How the stylized mesh's own openings follow the video's, before it is drawn: the most a
  // clip of it can show.
  std::vector<double> mesh_mouth, mesh_eyes;
  for (int t = 0; t < t_count; ++t) {
    const render::Vertices v = frame_vertices(rig, motion, t);
    face::Mesh468 m(kPoints);
    for (int i = 0; i < kPoints; ++i) m[i] = {v(i, 0), v(i, 1), v(i, 2)};
    mesh_mouth.push_back(mouth_opening(m));
    mesh_eyes.push_back(eye_opening(m));
  }
  motion.mesh_follow_r = {core::pearson(mouth, mesh_mouth), core::pearson(eyes, mesh_eyes)};
  const auto gain = [&](const std::vector<double>& mesh, double video_variation) {
    return video_variation > 0 ? std::sqrt(variation(mesh) / video_variation) : 0.0;
  };
  motion.mesh_follow_gain = {gain(mesh_mouth, mouth_variation), gain(mesh_eyes, eyes_variation)};
  return motion;
}

void add_neutral_missed_yaw(Motion& motion, double missed_yaw_deg) {
  for (Eigen::Quaterniond& q : motion.rotations) {
    face::HeadPose p;
    p.rotation = q.toRotationMatrix();
    face::set_angles(p);
    q = Eigen::Quaterniond(
        face::head_rotation(p.yaw_deg + missed_yaw_deg, p.pitch_deg, p.roll_deg));
  }
  motion.neutral_missed_yaw_deg += missed_yaw_deg;
}

render::Vertices frame_vertices(const Rig& rig, const Motion& motion, size_t frame) {
  render::Vertices v = rig.mesh.vertices;
  for (size_t i = 0; i < motion.targets.size(); ++i) {
    const double w = motion.weights.at(frame)[i];
    if (w != 0) v += w * motion.targets[i].displacement;
  }
  return v;
}

std::vector<exporter::Animation> motion_animations(const Motion& motion) {
  std::vector<exporter::Animation> animations;
  animations.push_back({"reenactment", motion.times, motion.weights, motion.rotations});
  for (size_t i = motion.basis_size; i < motion.targets.size(); ++i) {
    std::vector<double> off(motion.targets.size(), 0.0), on = off;
    on[i] = 1.0;
    animations.push_back({"expression:" + motion.targets[i].name, {0.0, 1.0}, {off, on}, {}});
  }
  return animations;
}

}  // namespace p3d::reenactment
