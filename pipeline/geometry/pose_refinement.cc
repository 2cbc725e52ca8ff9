#include "pipeline/geometry/pose_refinement.h"

#include <optional>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "pipeline/face/mirror.h"
#include "pipeline/geometry/canonical_texture.h"
#include "pipeline/geometry/head_frame.h"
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

// `initial` with the yaw and roll of `turn`.
face::HeadPose posed(const face::HeadPose& initial, const Turn& turn) {
  face::HeadPose pose = initial;
  pose.rotation = face::head_rotation(turn.yaw_deg, initial.pitch_deg, turn.roll_deg);
  face::set_angles(pose);
  return pose;
}

// search_turn on one image: each look draws the mesh turned back, with the image's colours.
// `initial` is the face mesh's estimate of `mesh`.
TurnSearch search_image(const face::FaceAnalyzer& analyzer, const cv::Mat& image,
                        const face::Mesh468& mesh, const face::HeadPose& initial, int max_rounds) {
  const render::Mesh in_image = face_mesh(mesh);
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
  const LookFn look_at = [&](const Turn& estimate) -> std::optional<Turn> {
    const face::HeadPose turn = head_frame_turn(posed(initial, estimate));
    render::Mesh frontal = in_image;
    frontal.vertices = turn_vertices(in_image.vertices, turn, true);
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
  return search_turn(Turn{initial.yaw_deg, initial.roll_deg}, look_at, search_options);
}

}  // namespace

PoseRefinement refine_head_pose(const face::FaceAnalyzer& analyzer, const cv::Mat& image,
                                const face::Mesh468& mesh, int max_rounds) {
  PoseRefinement out;
  out.initial = face::estimate_head_pose(mesh);
  cv::Mat flipped;
  cv::flip(image, flipped, 1);
  const face::Mesh468 mirror = face::mirror_mesh(mesh, static_cast<double>(image.cols - 1));
  const TurnSearch seen = search_image(analyzer, image, mesh, out.initial, max_rounds);
  const TurnSearch mirrored =
      search_image(analyzer, flipped, mirror, face::estimate_head_pose(mirror), max_rounds);
  // A flip negates yaw and roll.
  const Turn turn{0.5 * (seen.turn.yaw_deg - mirrored.turn.yaw_deg),
                  0.5 * (seen.turn.roll_deg - mirrored.turn.roll_deg)};
  out.pose = posed(out.initial, turn);
  out.turn = head_frame_turn(out.pose);
  out.rounds = seen.rounds + mirrored.rounds;
  out.residual_deg = 0.5 * (seen.residual_deg + mirrored.residual_deg);
  return out;
}

}  // namespace p3d::geometry
