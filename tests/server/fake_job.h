#pragma once
// Test double of the pipeline's JobFn, for tests of queueing, cancellation, restart and limits:
// it takes `iterations` steps of 20 ms (default 3), reports progress, honours cancel, and writes
// a few artifacts plus one file that is not a published artifact. seed 13 fails with no_face.

#include <chrono>
#include <fstream>
#include <thread>

#include "proto/error.h"
#include "proto/job.h"

namespace p3d::testing {

inline void write_text(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream(path, std::ios::binary) << text;
}

inline JobOutcome fake_job(const JobInput& input, const ProgressFn& progress,
                           const std::atomic<bool>& cancel) {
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
  write_text(input.output_dir / "result.json",
             "{\"seed\": " + std::to_string(input.params.seed) + "}");
  write_text(input.output_dir / "views/0.png", "png bytes");
  write_text(input.output_dir / "secret.txt", "not an artifact");
  JobOutcome outcome;
  outcome.artifacts = {"model.glb", "result.json", "views/0.png", "secret.txt"};
  outcome.stage_seconds = {{"geometry", 0.02 * (steps / 2)},
                           {"texture", 0.02 * (steps - steps / 2)}};
  return outcome;
}

}  // namespace p3d::testing
