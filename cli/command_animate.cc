// `portrait3d animate`: a finished stylization animated again by another driving video, without
// its texture stage (pipeline::run_animation, the service's animation jobs).

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/job.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;

int run_animate_command(Args& args) {
  args.parse({"result", "driving", "out"}, {});
  if (args.help()) {
    std::cout << "  --result DIR   a stylize output folder (its rig.json and texture.png)\n"
                 "  --driving V    the driving video (MP4, MOV or WebM)\n"
                 "  --out DIR      model.glb with the motion, reenactment.webm, animation.json\n";
    return 0;
  }
  args.expect_positionals(0, 0, "flags only (see --help)");
  for (const char* required : {"result", "driving", "out"}) {
    if (!args.has(required)) {
      throw Error(ErrorCode::kInvalidArgument, std::string("--") + required + " is required");
    }
  }
  JobInput input;
  const fs::path result = *args.value("result");
  input.rig = result / "rig.json";
  input.texture = result / "texture.png";
  input.driving_video = *args.value("driving");
  input.output_dir = *args.value("out");
  fs::create_directories(input.output_dir);
  const std::atomic<bool> cancel{false};
  const JobOutcome outcome = pipeline::run_animation(
      input,
      [](const JobProgress& p) {
        std::fprintf(stderr, "[%s] %d/%d  job %3.0f%%\n", p.stage.c_str(), p.step, p.steps,
                     100.0 * p.fraction);
      },
      cancel);
  std::cout << nlohmann::json{{"out", input.output_dir.string()},
                              {"artifacts", outcome.artifacts},
                              {"stage_seconds", outcome.stage_seconds}}
                   .dump(2)
            << "\n";
  return 0;
}

P3D_COMMAND("animate", "animate --result DIR --driving VIDEO --out DIR",
            "animate a finished stylization again by a driving video (no texture stage)",
            run_animate_command);

}  // namespace
}  // namespace p3d::cli
