#pragma once
// glTF 2.0 binary export of a textured mesh: one primitive with positions, normals and one
// UV set, the texture as a PNG inside the binary chunk (a bufferView, not a data URI), and an
// unlit material (KHR_materials_unlit) so viewers show the texture as painted. The mesh is
// converted from the photo's frame (mesh.h) to glTF's: metres, y up, the face looking at +z,
// centred on its bounding box. Optionally the mesh carries morph targets (named, per-vertex
// displacements) and animations of their weights and of the head's rotation, so that a viewer
// plays a reenactment or sets an expression.

#include <filesystem>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"

namespace p3d::exporter {

struct MorphTarget {
  std::string name;
  render::Vertices displacement;  // per vertex, in the mesh's frame and units (mesh.h)
};

// Keyframes, linearly interpolated: at times[i] the targets have weights[i] (one per target of
// GlbOptions::targets) and the head rotations[i] (in the mesh's frame, about the mesh's centre;
// empty = the animation does not turn the head).
struct Animation {
  std::string name;
  std::vector<double> times;  // seconds, increasing
  std::vector<std::vector<double>> weights;
  std::vector<Eigen::Quaterniond> rotations;
};

struct GlbOptions {
  double face_size_m = 0.2;  // the larger of the mesh's width and height, metres
  std::string name = "portrait3d";
  std::vector<MorphTarget> targets;  // listed in the mesh's extras.targetNames
  std::vector<Animation> animations;
};

// The .glb file's bytes. `texture` is 8-bit BGR. Throws p3d::Error(kInvalidArgument) for a bad
// mesh, texture or option.
std::string glb_bytes(const render::Mesh& mesh, const cv::Mat& texture,
                      const GlbOptions& options = {});

// Writes glb_bytes() to `path`. Throws p3d::Error(kInternal) naming the file if it cannot.
void write_glb(const std::filesystem::path& path, const render::Mesh& mesh, const cv::Mat& texture,
               const GlbOptions& options = {});

}  // namespace p3d::exporter
