// `portrait3d stylize`: one job from the command line, the same pipeline the service runs.

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>

#include "cli/args.h"
#include "cli/command.h"
#include "cli/job_flags.h"
#include "pipeline/core/torch_profile.h"
#include "pipeline/job.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

int run_stylize_command(Args& args) {
  args.parse({"content",
              "style",
              "out",
              "preset",
              "seed",
              "style-weight",
              "content-weight",
              "scale",
              "likeness-floor",
              "iterations",
              "view-size",
              "texture-size",
              "content-landmarks",
              "style-landmarks",
              "feature-net",
              "precision",
              "profile",
              "score-every",
              "preview-every",
              "detail-levels",
              "driving",
              "identity-weight",
              "portrait-guide-weight"},
             {"no-views", "no-portrait", "no-bust"});
  if (args.help()) return 0;
  args.expect_positionals(0, 0, "flags only (see --help)");
  for (const char* required : {"content", "style", "out"}) {
    if (!args.has(required)) {
      throw Error(ErrorCode::kInvalidArgument, std::string("--") + required + " is required");
    }
  }
  JobInput input;
  input.content_image = *args.value("content");
  input.style_image = *args.value("style");
  input.output_dir = *args.value("out");
  input.params = job_params_from_flags(args);
  if (auto driving = args.value("driving")) input.driving_video = *driving;
  fs::create_directories(input.output_dir);
  pipeline::StylizeExtras extras;
  extras.feature_net = args.value_or("feature-net", "");
  extras.precision = args.value_or("precision", "");
  extras.write_views = !args.has("no-views");
  extras.score_every = args.int_or("score-every", extras.score_every, 0, 5000);
  extras.preview_every = args.int_or("preview-every", extras.preview_every, 0, 5000);
  extras.detail_levels = args.int_or("detail-levels", extras.detail_levels, -1, 4);
  extras.identity_weight = args.double_or("identity-weight", extras.identity_weight, 0.0, 10.0);

  const ProgressFn progress = [&](const JobProgress& p) {
    // One line per step; the texture stage reports every iteration.
    std::fprintf(stderr, "[%s] %d/%d  job %3.0f%%\n", p.stage.c_str(), p.step, p.steps,
                 100.0 * p.fraction);
  };
  const std::atomic<bool> cancel{false};
  std::optional<core::TorchProfile> profile;
  if (auto path = args.value("profile")) profile.emplace(*path);
  const JobOutcome outcome = pipeline::run_stylize(input, extras, progress, cancel);
  profile.reset();  // writes the trace
  std::cout << json{{"out", input.output_dir.string()},
                    {"artifacts", outcome.artifacts},
                    {"stage_seconds", outcome.stage_seconds}}
                   .dump(2)
            << "\n";
  return 0;
}

P3D_COMMAND(
    "stylize",
    "stylize --content PHOTO --style ARTWORK --out DIR [--preset fast|default|high] "
    "[--seed N] [--style-weight W] [--content-weight W] [--scale K] [--likeness-floor F] "
    "[--iterations N] "
    "[--view-size PX] [--texture-size PX] [--content-landmarks F] [--style-landmarks F] "
    "[--feature-net NAME] [--precision auto|float32|bfloat16] [--score-every N] "
    "[--preview-every N] [--detail-levels N] [--identity-weight W] [--profile TRACE.json] "
    "[--no-views] [--no-portrait] [--no-bust] [--portrait-guide-weight W] [--driving VIDEO]",
    "stylize a photo after an artwork: model.glb, texture, views, portrait.png, portrait.glb, "
    "result.json; with "
    "--driving, the head animated by the video (reenactment.webm)",
    run_stylize_command);

}  // namespace
}  // namespace p3d::cli
