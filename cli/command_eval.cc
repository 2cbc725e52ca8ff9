// `portrait3d eval`: identity and style scores of whole stylizations against the geometry-only
// and 2D STROTSS baselines over content photos x artworks (pipeline/evaluation).

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "cli/job_flags.h"
#include "pipeline/core/comma_list.h"
#include "pipeline/evaluation/evaluation.h"
#include "pipeline/evaluation/likeness_sweep.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

int run_eval(Args& args) {
  args.parse(
      {"content-dir", "style-dir", "out", "pairs", "pair", "preset", "iterations", "view-size",
       "texture-size", "seed", "feature-net", "precision", "style-weight", "content-weight",
       "identity-weight", "likeness-floor", "likeness-sweep", "portrait-guide-weight"},
      {"no-2d", "no-portrait"});
  if (args.help()) {
    std::cout << "  --pairs N                 the first N of all content x style pairs, "
                 "ordered so every image appears (N >= the larger count; default all)\n"
                 "  --pair CONTENT:STYLE      one pair by file name or stem; repeat for more\n"
                 "  --no-2d                   skip the 2D STROTSS baseline (to compare networks)\n"
                 "  --no-portrait             skip the whole-picture methods (portrait.png and "
                 "whole-image 2D STROTSS)\n"
                 "  --identity-weight W       scale of the texture loss's identity term, 0 = off "
                 "(default 1)\n"
                 "  --likeness-floor F        least share of the photo texture's identity ours "
                 "keeps, 0 = off (default 0.9)\n"
                 "  --likeness-sweep W,W,...  run once per likeness (content weight), ascending; "
                 "writes DIR/tradeoff.json and DIR/tradeoff.png (style and identity against it)\n"
                 "  writes DIR/eval.json, DIR/eval.png, DIR/pairs/<content>__<style>.png and "
                 "DIR/pairs/<content>__<style>_portrait.png\n";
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
  options.identity_weight = args.double_or("identity-weight", 1.0, 0.0, 10.0);
  options.with_2d = !args.has("no-2d");
  options.with_portrait = !args.has("no-portrait");
  std::filesystem::create_directories(options.out_dir);
  const auto log = [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); };
  if (const auto sweep = args.value("likeness-sweep")) {
    std::vector<double> weights;
    for (const std::string& w : core::split_comma_list(*sweep)) {
      try {
        size_t used = 0;
        weights.push_back(std::stod(w, &used));
        if (used != w.size()) throw std::invalid_argument(w);
      } catch (const std::logic_error&) {
        throw Error(ErrorCode::kInvalidArgument, "--likeness-sweep: '" + w + "' is not a number");
      }
    }
    const nlohmann::json tradeoff = evaluation::run_likeness_sweep(options, weights, log);
    for (const auto& p : tradeoff.at("points")) {
      const auto& s = p.at("ours");
      std::printf(
          "content_weight %-6g identity top-1 %.3f  style top-1 %.3f  identity cos %.3f  "
          "style distance %.3f\n",
          p.at("content_weight").get<double>(), s.at("identity_top1").get<double>(),
          s.at("style_top1").get<double>(), s.at("identity_cos_mean").get<double>(),
          s.at("style_distance_mean").get<double>());
    }
    return 0;
  }
  const nlohmann::json report = evaluation::run_evaluation(options, log);
  std::cout << evaluation::summary_table(report);
  return 0;
}

P3D_COMMAND("eval",
            "eval --content-dir DIR --style-dir DIR --out DIR [--pairs N | --pair CONTENT:STYLE "
            "...] [--preset fast|default|high] [--iterations N] [--view-size PX] "
            "[--texture-size PX] [--seed N] [--style-weight W] [--content-weight W] "
            "[--feature-net NAME] [--precision auto|float32|bfloat16] [--identity-weight W] "
            "[--likeness-floor F] [--likeness-sweep W,W,...] [--no-2d] [--no-portrait] "
            "[--portrait-guide-weight W]",
            "identity and style scores of stylizations vs geometry-only and 2D baselines",
            run_eval);

}  // namespace
}  // namespace p3d::cli
