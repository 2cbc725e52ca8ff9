#include "pipeline/geometry/pose_refinement.h"

#include <optional>

#include <Eigen/Geometry>

#include "pipeline/face/mirror.h"
#include "pipeline/geometry/canonical_texture.h"
#include "pipeline/geometry/face_topology.h"
#include "pipeline/geometry/turn_search.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"

namespace p3d::geometry {
namespace {

// Side of the pictures looked at, and the share of it the face fills: as large as BlazeFace
// needs, small enough to cost a few milliseconds.
constexpr int kLookSize = 256;
constexpr double kLookFill = 0.6;
constexpr int kLookTexture = 256;

render::Mesh coarse_mesh(const face::Mesh468& points) {
  static const FaceTopology topology = load_face_topology();
  render::Mesh mesh;
  mesh.faces = topology.faces;
  mesh.uv = topology.uv;
  mesh.vertices = render::Vertices(kFaceMeshPoints, 3);
  for (int i = 0; i < kFaceMeshPoints; ++i) {
    mesh.vertices.row(i) << points[i][0], points[i][1], points[i][2];
  }
  return mesh;
}

}  // namespace

PoseRefinement refine_head_pose(const face::FaceAnalyzer& analyzer, const cv::Mat& image,
                                const face::Mesh468& mesh, int max_rounds) {
  PoseRefinement out;
  out.initial = face::estimate_head_pose(mesh);
  const render::Mesh in_image = coarse_mesh(mesh);
  TextureOptions texture_options;
  texture_options.size = kLookTexture;
  texture_options.fill_rim = false;  // the pose is read from the face as the photo shows it
  const cv::Mat texture = project_texture(in_image, image, texture_options).texture;
  render::RenderOptions render_options;
  render_options.texture_width = render_options.texture_height = kLookTexture;
  render_options.cull_back_faces = true;
  face::FaceOptions look;
  look.label = "frontalised face";
  look.method = face::Method::kBlazeface;
  const auto turn_of = [&](const Turn& turn) {
    face::HeadPose pose = out.initial;
    pose.rotation = face::head_rotation(turn.yaw_deg, 0, turn.roll_deg);
    face::set_angles(pose);
    return pose;
  };
  const LookFn look_at = [&](const Turn& estimate) -> std::optional<Turn> {
    const face::HeadPose turn = turn_of(estimate);
    render::Mesh frontal = in_image;
    const Eigen::Matrix3d back = turn.rotation.transpose();
    for (Eigen::Index i = 0; i < frontal.vertices.rows(); ++i) {
      frontal.vertices.row(i) =
          (back * (in_image.vertices.row(i).transpose() - turn.centre) + turn.centre).transpose();
    }
    const render::Camera camera =
        render::orbit_camera(frontal, 0, 0, kLookSize, kLookSize, kLookFill);
    const cv::Mat picture = render::shade(render::render(frontal, camera, render_options), texture,
                                          cv::Scalar::all(255));
    try {
      const face::HeadPose seen =
          face::estimate_head_pose(face::analyze_with_mirror(analyzer, picture, look).face.mesh468);
      return Turn{seen.yaw_deg, seen.roll_deg};
    } catch (const Error& e) {
      if (e.code() != ErrorCode::kNoFace) throw;
      return std::nullopt;
    }
  };
  TurnSearchOptions search_options;
  search_options.max_rounds = max_rounds;
  const TurnSearch search =
      search_turn(Turn{out.initial.yaw_deg, out.initial.roll_deg}, look_at, search_options);
  out.turn = turn_of(search.turn);
  out.rounds = search.rounds;
  out.residual_deg = search.residual_deg;
  out.pose = out.initial;
  out.pose.rotation =
      face::head_rotation(search.turn.yaw_deg, out.initial.pitch_deg, search.turn.roll_deg);
  face::set_angles(out.pose);
  return out;
}

}  // namespace p3d::geometry
