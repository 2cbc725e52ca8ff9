#pragma once
// Head pose of a face: a rigid fit of its 468-point face mesh to MediaPipe's canonical frontal,
// upright head (asset face_geometry), by weighted orthogonal Procrustes with scale (Umeyama)
// over the points MediaPipe's face-geometry module weights as stable. Pose is what separates
// how a face is turned from what shape it has: landmarks and meshes are frontalised through it
// before anything compares shapes.
//
// Frames: image pixels, x right, y down, z away from the camera (face_detector.h). The canonical
// head has the same axes. A pose's rotation maps the canonical head into the image:
//   rotation = Rz(roll) * Rx(-pitch) * Ry(-yaw)
// which is the turn render::orbit_camera(yaw, pitch) gives a frontal mesh, then a roll: a photo
// of pose (yaw, pitch) looks like the frontal result's view at that yaw and pitch. Positive yaw
// turns the face towards the viewer's right (the nose moves to larger x), positive pitch shows
// more of the chin, positive roll turns the face clockwise on screen.

#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "pipeline/face/face_detector.h"

namespace p3d::face {

struct HeadPose {
  double yaw_deg = 0, pitch_deg = 0, roll_deg = 0;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();  // canonical head -> image
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();        // image point the head turns about
  double scale = 1;                                        // image pixels per canonical centimetre
  double rms_px = 0;  // weighted RMS distance of the fitted points after the fit, pixels
};

// rotation of the given angles, in the convention above.
Eigen::Matrix3d head_rotation(double yaw_deg, double pitch_deg, double roll_deg);

// The 468-point canonical head (centimetres, the frame above) and the Procrustes weight of each
// point (0 for most), loaded once. Throws p3d::Error(kAssetMissing).
struct CanonicalHead {
  std::vector<Point3> points;
  std::vector<double> weights;
};
const CanonicalHead& canonical_head();

// The pose of a 468-point mesh: the weighted 3D fit of the canonical head to it. The face mesh
// reports a strongly turned head as turned less than it is (a mask of a head rendered at 30
// degrees reads about 20), so callers that can look at the result again refine this estimate
// (geometry::refine_head_pose). Throws p3d::Error(kInvalidArgument) for another size or a
// degenerate mesh.
HeadPose estimate_head_pose(const Mesh468& mesh);

// Sets yaw, pitch and roll from pose.rotation.
void set_angles(HeadPose& pose);

// Points turned to frontal about pose.centre: rotation^T (p - centre) + centre, so the face
// keeps its size and place in the image and only its turn is taken out.
Mesh468 frontalize(const Mesh468& mesh, const HeadPose& pose);

// Frontal-frame displacements of landmarks turned back into the image: image landmarks
// `origin` plus the image-plane part of rotation * (to - from), for drawing frontal-frame
// results over the photo.
Landmarks68 unfrontalize_displacement(const Landmarks68& origin, const Landmarks68& from,
                                      const Landmarks68& to, const HeadPose& pose);

// {"yaw_deg", "pitch_deg", "roll_deg", "scale", "rms_px"}.
nlohmann::json head_pose_json(const HeadPose& pose);

}  // namespace p3d::face
