#include "pipeline/geometry/head_frame.h"

#include <Eigen/Geometry>

#include "pipeline/face/mirror.h"
#include "pipeline/geometry/canonical_texture.h"
#include "pipeline/geometry/face_topology.h"
#include "pipeline/geometry/unseen_side.h"

namespace p3d::geometry {
namespace {

const FaceTopology& topology() {
  static const FaceTopology loaded = load_face_topology();
  return loaded;
}

}  // namespace

face::HeadPose head_frame_turn(const face::HeadPose& pose) {
  face::HeadPose turn = pose;
  turn.rotation = pose.rotation * face::head_rotation(0, pose.pitch_deg, 0).transpose();
  face::set_angles(turn);
  return turn;
}

render::Vertices turn_vertices(const render::Vertices& v, const face::HeadPose& turn,
                               bool to_canonical) {
  const Eigen::Matrix3d r = to_canonical ? turn.rotation.transpose() : turn.rotation;
  render::Vertices out(v.rows(), 3);
  for (Eigen::Index i = 0; i < v.rows(); ++i) {
    out.row(i) = (r * (v.row(i).transpose() - turn.centre) + turn.centre).transpose();
  }
  return out;
}

render::Mesh face_mesh(const face::Mesh468& points) {
  render::Mesh mesh;
  mesh.faces = topology().faces;
  mesh.uv = topology().uv;
  mesh.vertices = render::Vertices(static_cast<Eigen::Index>(points.size()), 3);
  for (size_t i = 0; i < points.size(); ++i) {
    mesh.vertices.row(static_cast<Eigen::Index>(i)) << points[i][0], points[i][1], points[i][2];
  }
  return mesh;
}

render::Vertices canonical_vertices(const render::Mesh& in_photo, const face::HeadPose& turn) {
  return fill_unseen_side(in_photo, turn_vertices(in_photo.vertices, turn, true),
                          face::mesh_mirror_table());
}

Landmarks68 frontal_landmarks(const face::FaceAnalyzer& analyzer, const Landmarks68& landmarks,
                              const face::Mesh468& mesh, const face::HeadPose& turn) {
  const render::Mesh in_photo = face_mesh(mesh);
  const render::Vertices canonical = canonical_vertices(in_photo, turn);
  face::Mesh468 filled(mesh.size());
  for (size_t i = 0; i < mesh.size(); ++i) {
    const auto row = canonical.row(static_cast<Eigen::Index>(i));
    filled[i] = {row(0), row(1), row(2)};
  }
  Landmarks68 frontal = analyzer.mesh_to_landmarks68(filled);
  const Landmarks68 on_mesh = analyzer.mesh_to_landmarks68(mesh);
  const Eigen::Matrix3d back = turn.rotation.transpose();
  std::vector<Eigen::Vector2d> offset(frontal.size());
  for (size_t i = 0; i < frontal.size(); ++i) {
    const Eigen::Vector3d seen(landmarks.at(i)[0] - on_mesh[i][0],
                               landmarks.at(i)[1] - on_mesh[i][1], 0.0);
    offset[i] = (back * seen).head<2>();
  }
  // The photo looks along +z: a landmark's vertex faces it by the cosine -n.z.
  const render::Vertices normals = render::vertex_normals(in_photo);
  const auto facing = [&](size_t i) { return -normals(topology().vtx68.at(i), 2); };
  const auto& mirror = face::landmark_mirror_table();
  for (size_t i = 0; i < frontal.size(); ++i) {
    const auto m = static_cast<size_t>(mirror.at(i));
    Eigen::Vector2d o = offset[i];
    if (i < static_cast<size_t>(kJawPoints) && m != i) {
      const MirrorBlend blend = mirror_blend(facing(i), facing(m));
      if (blend.mirror > 0) {
        const Eigen::Vector2d mirrored(-offset[m].x(), offset[m].y());
        o = (blend.own * offset[i] + blend.mirror * mirrored) / (blend.own + blend.mirror);
      }
    }
    frontal[i] = {frontal[i][0] + o.x(), frontal[i][1] + o.y()};
  }
  return frontal;
}

}  // namespace p3d::geometry
