// `portrait3d eval`: identity and style scores of whole stylizations against the geometry-only
// and 2D STROTSS baselines over content photos x artworks (pipeline/evaluation).

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "cli/job_flags.h"
#include "pipeline/evaluation/evaluation.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

int run_eval(Args& args) {
  args.parse(
      {"content-dir", "style-dir", "out", "pairs", "pair", "preset", "iterations", "view-size",
       "texture-size", "seed", "feature-net", "precision", "style-weight", "content-weight"},
      {"no-2d"});
  if (args.help()) {
    std::cout << "  --pairs N                 the first N of all content x style pairs, "
                 "ordered so every image appears (N >= the larger count; default all)\n"
                 "  --pair CONTENT:STYLE      one pair by file name or stem; repeat for more\n"
                 "  --no-2d                   skip the 2D STROTSS baseline (to compare networks)\n"
                 "  writes DIR/eval.json, DIR/eval.png and DIR/pairs/<content>__<style>.png\n";
    return 0;
  }
  args.expect_positionals(0, 0, "flags only (see --help)");
  for (const char* required : {"content-dir", "style-dir", "out"}) {
    if (!args.has(required)) {
      throw Error(ErrorCode::kInvalidArgument, std::string("--") + required + " is required");
    }
  }
  if (args.has("pairs") && args.has("pair")) {
    throw Error(ErrorCode::kInvalidArgument, "--pairs and --pair exclude each other");
  }
  evaluation::EvalOptions options;
  options.content_dir = *args.value("content-dir");
  options.style_dir = *args.value("style-dir");
  options.out_dir = *args.value("out");
  options.pairs = args.int_or("pairs", 0, 1, 1000000);
  options.named_pairs = pair_flags(args);
  options.params = job_params_from_flags(args);
  options.feature_net = args.value_or("feature-net", "");
  options.precision = args.value_or("precision", "");
  options.with_2d = !args.has("no-2d");
  std::filesystem::create_directories(options.out_dir);

  const nlohmann::json report = evaluation::run_evaluation(
      options, [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  std::cout << evaluation::summary_table(report);
  return 0;
}

P3D_COMMAND("eval",
            "eval --content-dir DIR --style-dir DIR --out DIR [--pairs N | --pair CONTENT:STYLE "
            "...] [--preset fast|default|high] [--iterations N] [--view-size PX] "
            "[--texture-size PX] [--seed N] [--style-weight W] [--content-weight W] "
            "[--feature-net NAME] [--precision auto|float32|bfloat16] [--no-2d]",
            "identity and style scores of stylizations vs geometry-only and 2D baselines",
            run_eval);

}  // namespace
}  // namespace p3d::cli
