#pragma once
// Test double of the pipeline's JobFn, for tests of queueing, cancellation, restart and limits:
// it takes `iterations` steps of 20 ms (default 3), reports progress, honours cancel, and writes
// a few artifacts plus one file that is not a published artifact. seed 13 fails with no_face.
// As the pipeline does, a stylization also writes rig.json and texture.png (over 1 MiB, so a
// shared store keeps it in several chunks), and with a driving video reenactment.webm (here a
// copy of the video) and result.json's "reenactment" (here the limits it was given). An
// animation job (input.rig set) writes model.glb, reenactment.webm (the video again) and
// animation.json, which quotes its rig and the sha256 of its texture: a test sees exactly
// which inputs the job was handed.

#include <chrono>
#include <fstream>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "pipeline/core/sha256.h"
#include "proto/error.h"
#include "proto/job.h"

namespace p3d::testing {

inline void write_text(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

inline std::string read_text(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// The fake texture.png of a stylization with `seed`.
inline std::string fake_texture(uint64_t seed) {
  std::string bytes((1 << 20) + 17, '\0');
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = char((i * 31 + seed * 7) % 251);
  return bytes;
}

inline JobOutcome fake_animation(const JobInput& input) {
  write_text(input.output_dir / "model.glb", "glTF fake animated model");
  write_text(input.output_dir / "reenactment.webm", read_text(input.driving_video));
  write_text(input.output_dir / "animation.json",
             nlohmann::json{{"rig", read_text(input.rig)},
                            {"texture_sha256", core::sha256_file_hex(input.texture)},
                            {"video", input.driving_video.filename().string()}}
                 .dump());
  JobOutcome outcome;
  outcome.artifacts = {"model.glb", "reenactment.webm", "animation.json"};
  outcome.stage_seconds = {{"tracking", 0.01}, {"animation", 0.01}};
  return outcome;
}

inline JobOutcome fake_job(const JobInput& input, const ProgressFn& progress,
                           const std::atomic<bool>& cancel) {
  if (!input.rig.empty()) return fake_animation(input);
  if (input.params.seed == 13)
    throw Error(ErrorCode::kNoFace, "no face found in the content image");
  const int steps = input.params.iterations > 0 ? input.params.iterations : 3;
  for (int i = 0; i < steps; ++i) {
    if (cancel) throw Error(ErrorCode::kCanceled, "canceled");
    JobProgress p;
    p.stage = i < steps / 2 ? "geometry" : "texture";
    p.step = i;
    p.steps = steps;
    p.fraction = double(i) / steps;
    progress(p);
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  write_text(input.output_dir / "model.glb",
             "glTF fake model of " + input.content_image.filename().string());
  nlohmann::json result = {{"seed", input.params.seed}};
  write_text(input.output_dir / "views/0.png", "png bytes");
  write_text(input.output_dir / "secret.txt", "not an artifact");
  write_text(input.output_dir / "rig.json",
             "{\"rig of seed\": " + std::to_string(input.params.seed) + "}");
  write_text(input.output_dir / "texture.png", fake_texture(input.params.seed));
  JobOutcome outcome;
  outcome.artifacts = {"model.glb",  "result.json", "views/0.png",
                       "secret.txt", "rig.json",    "texture.png"};
  if (!input.driving_video.empty()) {
    write_text(input.output_dir / "reenactment.webm", read_text(input.driving_video));
    const VideoLimits& limits = input.driving_limits;
    result["reenactment"] = {{"video", input.driving_video.filename().string()},
                             {"max_bytes", limits.max_bytes},
                             {"max_seconds", limits.max_seconds},
                             {"max_frames", limits.max_frames},
                             {"max_pixels", limits.max_pixels}};
    outcome.artifacts.push_back("reenactment.webm");
  }
  write_text(input.output_dir / "result.json", result.dump());
  outcome.stage_seconds = {{"geometry", 0.02 * (steps / 2)},
                           {"texture", 0.02 * (steps - steps / 2)}};
  return outcome;
}

}  // namespace p3d::testing
