// `portrait3d eval-landmarks`: the paper's Table 1 (FID on PCA coefficients) on held-out data.

#include <cstdio>
#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/translation/evaluation.h"
#include "pipeline/translation/model_files.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;

// A row name from what the model was trained with.
std::string describe(const fs::path& dir) {
  const nlohmann::json meta =
      translation::read_model_geometry(dir / translation::kModelJson).metadata;
  const double class_weight = meta.at("options").at("class_weight");
  const int synthetic = meta.at("synthetic_art").at("count");
  std::string name = class_weight > 0 ? "network" : "network w/o class loss";
  if (synthetic > 0) name += " +" + std::to_string(synthetic) + " synthetic art";
  return name;
}

int run_eval_landmarks(Args& args) {
  args.parse({"model", "ablation", "extra", "photo-landmarks", "art-landmarks"}, {});
  if (args.help()) {
    std::cout << "Flags (lists are comma-separated; data defaults read ../shared/data/landmarks):\n"
                 "  --model DIR      the full model (default: the models/translation found)\n"
                 "  --ablation DIR   the model trained without class loss (default:\n"
                 "                   MODEL/ablation-no-class)\n"
                 "  --extra DIR,..   more models, one row each (default: MODEL/ablation-* others)\n"
                 "  --photo-landmarks F,..  --art-landmarks F,..  the data the models came from\n";
    return 0;
  }
  args.expect_positionals(0, 0, "no positional arguments");
  const fs::path model = args.value_or("model", translation::default_model_dir().string());
  const fs::path ablation = args.value_or("ablation", (model / "ablation-no-class").string());
  std::vector<fs::path> dirs = {model, ablation};
  if (args.has("extra")) {
    for (const fs::path& p : translation::split_path_list(*args.value("extra"))) dirs.push_back(p);
  } else if (fs::is_directory(model)) {
    std::vector<fs::path> found;
    for (const auto& entry : fs::directory_iterator(model)) {
      const std::string name = entry.path().filename().string();
      if (entry.is_directory() && name.rfind("ablation-", 0) == 0 && entry.path() != ablation &&
          fs::exists(entry.path() / translation::kModelJson)) {
        found.push_back(entry.path());
      }
    }
    std::sort(found.begin(), found.end());
    dirs.insert(dirs.end(), found.begin(), found.end());
  }
  std::vector<translation::EvalModel> models;
  for (const fs::path& d : dirs)
    models.push_back({describe(d) + " [" + d.filename().string() + "]", d});

  const translation::DefaultSources defaults =
      args.has("photo-landmarks") && args.has("art-landmarks")
          ? translation::DefaultSources{}
          : translation::default_landmark_sources();
  const auto photos = translation::read_landmark_sources(
      args.has("photo-landmarks") ? translation::split_path_list(*args.value("photo-landmarks"))
                                  : defaults.photos,
      nullptr);
  const auto art = translation::read_landmark_sources(
      args.has("art-landmarks") ? translation::split_path_list(*args.value("art-landmarks"))
                                : defaults.art,
      nullptr);
  const translation::EvalTable table = translation::evaluate_translation(models, photos, art);

  std::cout << "FID on the 32 PCA coefficients (space of " << model.string() << ", "
            << table.pca_explained * 100 << "% variance kept); " << table.photos
            << " held-out photos, each translated with every one of " << table.art
            << " held-out art sets (originals + mirror images)\n"
            << "  paper: reference = the same " << table.art << " styles (covariance rank "
            << table.reference_rank << " of 32)\n"
            << "  cross: styles from one half of the held-out caricatures, reference = the other "
            << table.half << " sets, mean of both directions\n"
            << "  LW: the same with Ledoit-Wolf shrunk covariances\n"
            << "  offset: mean |l_z - l_x| (PCA units); follows: mean cosine of l_z - l_x with "
               "the linear offset\n\n";
  std::printf("%-50s %8s %8s %8s %8s %7s %7s %5s\n", "method", "paper", "paper LW", "cross",
              "cross LW", "offset", "follows", "sets");
  for (const translation::EvalRow& row : table.rows) {
    std::printf("%-50s %8.3f %8.3f %8.3f %8.3f", row.method.c_str(), row.fid, row.fid_shrunk,
                row.fid_cross, row.fid_cross_shrunk);
    if (row.translates) {
      std::printf(" %7.3f %7.3f %5zu\n", row.offset, row.follows, row.samples);
    } else {
      std::printf(" %7s %7s %5zu\n", "-", "-", row.samples);
    }
  }
  // rows: [reference], copy, none, linear, full, ablation, extras
  const size_t first_model = table.rows.size() - models.size();
  const translation::EvalRow& none = table.rows[first_model - 2];
  const translation::EvalRow& linear = table.rows[first_model - 1];
  const translation::EvalRow& full = table.rows[first_model];
  bool beats = true;
  for (const auto& [label, field] :
       {std::pair{"paper", &translation::EvalRow::fid},
        std::pair{"paper LW", &translation::EvalRow::fid_shrunk},
        std::pair{"cross", &translation::EvalRow::fid_cross},
        std::pair{"cross LW", &translation::EvalRow::fid_cross_shrunk}}) {
    const double n = none.*field, l = linear.*field, f = full.*field;
    std::printf(
        "%s: full network vs no translation %.3f lower (%.1f%%), vs linear %.3f lower "
        "(%.1f%%)\n",
        label, n - f, 100 * (n - f) / n, l - f, 100 * (l - f) / l);
    beats = beats && f < n && f < l;
  }
  return beats ? 0 : 3;
}

P3D_COMMAND("eval-landmarks",
            "eval-landmarks [--model DIR] [--ablation DIR] [--extra DIR,..] "
            "[--photo-landmarks F,..] [--art-landmarks F,..]",
            "FID table of the landmark translation (paper Table 1) on held-out data",
            run_eval_landmarks);

}  // namespace
}  // namespace p3d::cli
