#include "pipeline/reenactment/motion.h"

#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "pipeline/geometry/face_topology.h"
#include "proto/error.h"
#include "tests/pipeline/geometry/synthetic_face.h"

namespace p3d::reenactment {
namespace {

// A rig over the dome stand-in for a face: the stylized mesh is the rest mesh widened by 20 %.
Rig dome_rig() {
  const geometry::FaceTopology t = geometry::load_face_topology();
  const geometry::Subdivision s = geometry::subdivide(t.faces, geometry::kFaceMeshPoints, 1);
  Rig rig;
  rig.mesh = geometry::dense_face_mesh(s, t.uv, geometry::testing::dome_points(t));
  rig.rest = rig.mesh.vertices;
  rig.mesh.vertices.col(0) = (rig.mesh.vertices.col(0).array() - 256) * 1.2 + 256;
  rig.pixels_per_cm = 10;
  rig.subdivisions = 1;
  return rig;
}

// Frames of the canonical head opening its mouth (lower lip, point 14, and the chin region
// down by up to 1 cm) and turning its head; `opening[t]` in [0, 1].
DrivingTrack synthetic_track(const std::vector<double>& opening) {
  DrivingTrack track;
  track.fps = 25;
  track.frames = static_cast<int>(opening.size());
  const face::CanonicalHead& head = face::canonical_head();
  for (size_t t = 0; t < opening.size(); ++t) {
    TrackedFrame f;
    f.index = static_cast<int>(t);
    f.shape = head.points;
    for (face::Point3& p : f.shape) {
      if (p[1] > head.points[14][1] - 0.05) p[1] += opening[t];  // y down: below the lower lip
    }
    f.pose.rotation = face::head_rotation(10.0 * std::sin(0.3 * t), 0, 0);
    track.tracked.push_back(f);
  }
  return track;
}

TEST(MotionTest, AFewTargetsCarryTheMotionAndTheWeightsFollowIt) {
  const Rig rig = dome_rig();
  std::vector<double> opening;
  for (int t = 0; t < 40; ++t) opening.push_back(0.5 - 0.5 * std::cos(0.4 * t));
  MotionOptions options;
  options.smoothing_radius = 0;
  const Motion motion = build_motion(rig, synthetic_track(opening), options);
  // One pattern scaled per frame: one component holds it.
  EXPECT_EQ(motion.basis_size, 1);
  EXPECT_LT(motion.residual_rms_px, 1e-6);
  ASSERT_EQ(motion.weights.size(), 40u);
  ASSERT_EQ(motion.frames.size(), 40u);
  EXPECT_NEAR(motion.times[10], 0.4, 1e-12);
  // Weights are scaled to a peak of 1.
  const double peak = *std::max_element(opening.begin(), opening.end());
  for (int t = 0; t < 40; ++t) {
    EXPECT_NEAR(std::abs(motion.weights[t][0]), opening[t] / peak, 1e-6) << t;
  }
  // The named expression of the widest-open frame, after the basis.
  ASSERT_EQ(motion.targets.size(), 2u);
  EXPECT_EQ(motion.targets[0].name, "motion_1");
  EXPECT_EQ(motion.targets[1].name, "mouth_open");
  // The widest frame moves the chin by 1 cm = 10 px of the stylized head, scaled by how much
  // the stylization stretched it there (about 1.2^0.5 for a 20 % wider face).
  // The track's step (the lower face moves, the upper stays) rings through the transfer that
  // keeps the original vertices' moves exact: dense vertices near it overshoot by about a tenth.
  const double moved = motion.targets[1].displacement.col(1).maxCoeff();
  EXPECT_GT(moved, 10 * 1.05);
  EXPECT_LT(moved, 10 * 1.2 * 1.15);
  EXPECT_GT(motion.targets[1].displacement.col(1).minCoeff(), -0.15 * moved);
  // The neutral frame is the rig's mesh; rotations are the frames' poses.
  EXPECT_LT((frame_vertices(rig, motion, 0) - rig.mesh.vertices).cwiseAbs().maxCoeff(), 1e-9);
  for (int t = 0; t < 40; ++t) {
    const Eigen::Quaterniond expected(face::head_rotation(10.0 * std::sin(0.3 * t), 0, 0));
    EXPECT_LT(motion.rotations[t].angularDistance(expected), 1e-9);
  }
  const std::vector<exporter::Animation> animations = motion_animations(motion);
  ASSERT_EQ(animations.size(), 2u);
  EXPECT_EQ(animations[0].name, "reenactment");
  EXPECT_EQ(animations[1].name, "expression:mouth_open");
  EXPECT_EQ(animations[1].weights.back(), (std::vector<double>{0, 1}));
}

TEST(MotionTest, ABlinkWithTooLittleEnergyForTheEnergyRuleKeepsItsTarget) {
  // The mouth opens and closes over the clip; the eyes blink once, moving two points by 1 mm:
  // far less than 1 % of the motion's energy.
  std::vector<double> opening;
  for (int t = 0; t < 40; ++t) opening.push_back(0.5 - 0.5 * std::cos(0.4 * t));
  DrivingTrack track = synthetic_track(opening);
  for (int t = 18; t < 22; ++t) {
    for (int lid : {159, 386}) track.tracked[t].shape[lid][1] += 0.1;  // y down: the lid closes
  }
  MotionOptions options;
  options.smoothing_radius = 0;
  const Motion motion = build_motion(dome_rig(), track, options);
  EXPECT_LT(motion.residual_curve.at(1), options.residual_energy);  // one component by energy
  EXPECT_EQ(motion.basis_size, 2);                                  // and one for the blink
  EXPECT_LE(motion.opening_errors[1], options.opening_error);
  EXPECT_GT(motion.mesh_follow_r[0], 0.99);  // the stylized mesh opens and blinks with the video
  EXPECT_GT(motion.mesh_follow_r[1], 0.99);
}

TEST(MotionTest, LidsAndLipsOfTheDenseMeshMoveAsFarAsTheVideos) {
  // Loop subdivision pulls each original vertex towards its neighbours, the lid across the
  // filled eye among them: carried through it as it is, a lid's move shrank to about half.
  Rig rig = dome_rig();
  rig.mesh.vertices = rig.rest;  // no stretch: the video's move in the head's pixels
  std::vector<double> opening(30, 0.0);
  DrivingTrack track = synthetic_track(opening);
  for (int t = 10; t < 20; ++t) {
    track.tracked[t].shape[159][1] += 0.1;  // the upper lid down by 1 mm = 1 px of the rig
    track.tracked[t].shape[14][1] += 0.2;   // the lower lip down by 2 mm
  }
  MotionOptions options;
  options.smoothing_radius = 0;
  const Motion motion = build_motion(rig, track, options);
  const render::Vertices moved = frame_vertices(rig, motion, 15) - rig.mesh.vertices;
  EXPECT_NEAR(moved(159, 1), 1.0, 0.02);
  EXPECT_NEAR(moved(14, 1), 2.0, 0.04);
  EXPECT_NEAR(moved(145, 1), 0.0, 0.02);  // the lower lid stays
  // The openings are over the eye-corner distance: moved as far in pixels, they spread by the
  // ratio of the video's head width (in the rig's pixels) to the rig's.
  const face::Point3 &a = face::canonical_head().points[33],
                     &b = face::canonical_head().points[263];
  const double video_width = std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]);
  const double width_ratio = video_width * rig.pixels_per_cm /
                             (rig.mesh.vertices.row(33) - rig.mesh.vertices.row(263)).norm();
  EXPECT_NEAR(motion.mesh_follow_gain[0] / width_ratio, 1.0, 0.05);
  EXPECT_NEAR(motion.mesh_follow_gain[1] / width_ratio, 1.0, 0.05);
}

TEST(MotionTest, ThinnerLipsMoveWithTheirJaw) {
  // The stylization halves the lower lip's height (a band 8 px each side of point 17, on a face
  // 300 px wide): the lip must still open about as far as the chin drops.
  Rig rig = dome_rig();
  rig.mesh.vertices = rig.rest;
  const double lip = rig.rest(17, 1);
  for (Eigen::Index v = 0; v < rig.rest.rows(); ++v) {
    const double dy = rig.rest(v, 1) - lip;
    if (std::abs(dy) < 8) rig.mesh.vertices(v, 1) = lip + 0.5 * dy;
  }
  std::vector<double> opening;
  for (int t = 0; t < 30; ++t) opening.push_back(0.5 - 0.5 * std::cos(0.4 * t));
  MotionOptions options;
  options.smoothing_radius = 0;
  const Motion motion = build_motion(rig, synthetic_track(opening), options);
  ASSERT_EQ(motion.targets.back().name, "mouth_open");
  const render::Vertices& open = motion.targets.back().displacement;
  EXPECT_GT(open(17, 1), 0.95 * open(152, 1));  // 0.85 with each vertex's own triangles
}

TEST(MotionTest, SmoothingTakesJitterOutButKeepsABlink) {
  Rig rig = dome_rig();
  rig.mesh.vertices = rig.rest;
  std::vector<double> opening(30, 0.0);
  DrivingTrack track = synthetic_track(opening);
  for (int t = 0; t < 30; ++t) {
    for (face::Point3& p : track.tracked[t].shape) p[0] += t % 2 ? 0.01 : -0.01;  // 0.1 mm
  }
  for (int lid : {159, 386}) track.tracked[15].shape[lid][1] += 0.4;  // a one-frame blink
  const Motion motion = build_motion(rig, track);                     // default smoothing
  const render::Vertices blink = frame_vertices(rig, motion, 15) - rig.mesh.vertices;
  EXPECT_GT(blink(159, 1), 0.9 * 4);  // 4 mm = 4 px of the rig; a plain average kept a third
  const render::Vertices step = frame_vertices(rig, motion, 6) - frame_vertices(rig, motion, 5);
  EXPECT_LT(std::abs(step(1, 0)), 0.5 * 0.2);  // the nose tip's jitter: 0.2 px a frame raw
}

TEST(MotionTest, TheNeutralFramesMissedYawTurnsEveryFrame) {
  std::vector<double> opening(12, 0.0);
  opening[5] = 1;
  Motion motion = build_motion(dome_rig(), synthetic_track(opening));
  const std::vector<Eigen::Quaterniond> before = motion.rotations;
  add_neutral_missed_yaw(motion, 3.5);
  EXPECT_EQ(motion.summary()["neutral_missed_yaw_deg"], 3.5);
  for (size_t t = 0; t < before.size(); ++t) {
    face::HeadPose was, now;
    was.rotation = before[t].toRotationMatrix();
    now.rotation = motion.rotations[t].toRotationMatrix();
    face::set_angles(was);
    face::set_angles(now);
    EXPECT_NEAR(now.yaw_deg - was.yaw_deg, 3.5, 1e-9) << t;
    EXPECT_NEAR(now.pitch_deg, was.pitch_deg, 1e-9);
    EXPECT_NEAR(now.roll_deg, was.roll_deg, 1e-9);
  }
}

TEST(MotionTest, AStillFaceHasNoNamedExpressions) {
  const Motion motion = build_motion(dome_rig(), synthetic_track(std::vector<double>(10, 0.0)));
  EXPECT_LT(motion.residual_rms_px, 1e-9);
  for (const auto& target : motion.targets) EXPECT_NE(target.name, "mouth_open");
}

TEST(MotionTest, RigSurvivesItsJsonForm) {
  const Rig rig = dome_rig();
  const Rig back = rig_from_json(rig_to_json(rig));
  EXPECT_EQ(back.mesh.faces, rig.mesh.faces);
  EXPECT_LT((back.mesh.uv - rig.mesh.uv).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((back.mesh.vertices - rig.mesh.vertices).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_LT((back.rest - rig.rest).cwiseAbs().maxCoeff(), 1e-4);
  EXPECT_EQ(back.pixels_per_cm, 10);
  nlohmann::json broken = rig_to_json(rig);
  broken["vertices"].erase(0);
  EXPECT_THROW(rig_from_json(broken), Error);
  EXPECT_THROW(rig_from_json(nlohmann::json::object()), Error);
}

}  // namespace
}  // namespace p3d::reenactment
