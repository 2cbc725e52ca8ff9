#pragma once
// `portrait3d eval`: quality of the stylization against two baselines over content photos x
// artworks. For each pair the geometry stage runs once, then
//   ours           the texture stage on the deformed mesh (the product),
//   geometry_only  the deformed mesh with the canonical photo texture (no texture stage),
//   strotss_2d     2D STROTSS on the flattened texture map (TextureStageOptions::flat),
// and the frontal render of each is scored (descriptors.h): identity cosine to the content
// photo, identity top-1 among the 5 contents most alike, style top-1 among the 5 artworks most
// alike (retrieval.h). The whole picture (portrait/portrait_stage.h) is scored beside them:
//   portrait             portrait.png, the job's whole-portrait output,
//   portrait_strotss_2d  whole-image STROTSS of the photo (no warp, no head, no guide),
// by the identity of their face, the style of the whole picture against the whole artwork's and
// the NME of the 68 landmarks found on them against the translated ones. Torch-free interface.

#include <filesystem>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "proto/job.h"

namespace p3d::evaluation {

struct EvalOptions {
  std::filesystem::path content_dir;  // the photos (.jpg, .jpeg, .png)
  std::filesystem::path style_dir;    // the artworks
  std::filesystem::path out_dir;      // eval.json, eval.png, pairs/*.png
  // Which pairs: `named_pairs` (content, style file names or stems) when given, else the first
  // `pairs` of select_pairs, 0 = all of them.
  int pairs = 0;
  std::vector<std::pair<std::string, std::string>> named_pairs;
  JobParams params;              // preset, iterations, view and texture size, seed, as stylize
  std::string feature_net;       // "" = the default (texture_stage.h)
  std::string precision;         // "" = the default (TextureStageOptions::precision)
  double identity_weight = 1.0;  // TextureStageOptions::identity_weight, for ours
  // The 2D STROTSS baseline costs as much as ours; comparing texture networks needs it once.
  bool with_2d = true;
  // The whole-portrait methods (portrait.png and the plain whole-image STROTSS of the photo).
  bool with_portrait = true;
};

// Every content x style pair once, ordered so that any first max(contents, styles) of them
// show every content and every style: diagonals (i, i + d) for d = 0, 1, ... along the longer
// side. Returns the first `count` (0 = all) as (content, style) indices. Throws
// p3d::Error(kInvalidArgument) when `count` is below max(contents, styles) or above the total.
std::vector<std::pair<int, int>> select_pairs(int contents, int styles, int count);

// One progress line: a pair and its stage.
using EvalLogFn = std::function<void(const std::string& line)>;

// Runs the evaluation and writes out_dir/eval.json (returned), out_dir/pairs/<content>__<style>.png
// (content, style, geometry-only, 2D, ours frontal, ours at yaw -30 and +30) and out_dir/eval.png
// (the strips stacked). A pair that fails (e.g. no face in the artwork) is recorded with its
// error code and skipped. Throws p3d::Error for bad options and for missing model files.
nlohmann::json run_evaluation(const EvalOptions& options, const EvalLogFn& log = {});

// The report's summary as a table: one row per method.
std::string summary_table(const nlohmann::json& report);

}  // namespace p3d::evaluation
