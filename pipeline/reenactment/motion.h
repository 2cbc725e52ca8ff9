#pragma once
// A driving track turned into motion of a stylized head (the paper's Section 6.1): each frame's
// displacement from the neutral frame (mouth closed, eyes open), with the head pose taken out,
// carried to the stylized head's size and onto its dense vertices, scaled by how much the
// stylization stretched the face there, then compressed into a few morph targets (PCA) with
// weights per frame; the head's rotation per frame rides beside them. Two named expressions
// taken from the video (mouth open, eyes closed) are added for editing. Torch-free.

#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <nlohmann/json.hpp>

#include "pipeline/export/glb_writer.h"
#include "pipeline/reenactment/driving_track.h"
#include "pipeline/render/mesh.h"

namespace p3d::reenactment {

// What a stylized result needs to be animated, kept with the job (rig.json) so that a finished
// job can be animated again without its texture stage.
struct Rig {
  render::Mesh mesh;         // the stylized mesh, canonical head frame (geometry_stage.h)
  render::Vertices rest;     // the undeformed content mesh there (same vertices)
  double pixels_per_cm = 1;  // the content head's scale (face::HeadPose::scale)
  int subdivisions = 2;      // rounds over the 468-point mesh that made the dense mesh
};

nlohmann::json rig_to_json(const Rig& rig);
// Throws p3d::Error(kInvalidArgument) for a malformed rig.
Rig rig_from_json(const nlohmann::json& json);

struct MotionOptions {
  int max_basis = 24;             // morph targets of the motion basis at most
  double residual_energy = 0.01;  // the basis grows until this share of the motion is left
  // ... and on until the mouth and eye openings (driving_track.h) it reproduces miss the
  // video's by at most this RMS share of their variation over the clip.
  double opening_error = 0.15;
  int smoothing_radius = 1;  // frames each side averaged against tracking jitter
  double jitter_cm = 0.05;   // ... where a point moves by about this or less (0: all alike)
};

struct Motion {
  // The basis (motion_1 ... motion_K), then the named expressions.
  std::vector<exporter::MorphTarget> targets;
  int basis_size = 0;
  int neutral = 0;                    // the tracked frame the displacements start from (weights 0)
  double neutral_missed_yaw_deg = 0;  // added to every yaw (add_neutral_missed_yaw)
  std::vector<double> times;          // seconds, one per tracked frame
  std::vector<int> frames;            // video frame of each
  std::vector<std::vector<double>> weights;   // per tracked frame, one per target
  std::vector<Eigen::Quaterniond> rotations;  // per tracked frame: the head's turn (image frame)
  std::vector<double> residual_curve;         // share of the motion left after 0, 1, ... components
  double residual_rms_px = 0;              // RMS over frames and vertices of what the basis misses
  std::array<double, 2> opening_errors{};  // mouth and eyes: RMS miss over their variation
  // Pearson r of the video's mouth and eye openings and the stylized mesh's at each frame.
  std::array<double, 2> mesh_follow_r{};
  // How far they move: the spread of the stylized mesh's openings over the video's (the
  // stylization's local stretch and face width make it differ from 1).
  std::array<double, 2> mesh_follow_gain{};
  nlohmann::json summary() const;
};

Motion build_motion(const Rig& rig, const DrivingTrack& track, const MotionOptions& options = {});

// The face mesh reads a turned head as turned less than it is (geometry/pose_refinement.h), and
// a frontalised shape keeps the part of the turn it missed. Every displacement from the neutral
// shape therefore also turns the head back by the neutral frame's missed part: a constant
// offset of the reenacted head's yaw (-3.5 degrees on a shared clip whose neutral frame is
// turned 12). `missed_yaw_deg`, the neutral frame's refined yaw minus the face mesh's, is added
// to every frame's yaw to undo it.
void add_neutral_missed_yaw(Motion& motion, double missed_yaw_deg);

// The stylized mesh's vertices at a tracked frame (before the head's turn).
render::Vertices frame_vertices(const Rig& rig, const Motion& motion, size_t frame);

// The glTF animations of a motion: "reenactment" (basis weights and head rotation per frame)
// and one "expression:NAME" per named expression, whose time is its weight (0 to 1 over a
// second), so that a viewer sets an expression by seeking.
std::vector<exporter::Animation> motion_animations(const Motion& motion);

}  // namespace p3d::reenactment
