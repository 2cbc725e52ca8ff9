#pragma once
// The paper's Table 1 on this project's data: FID on the 32 PCA coefficients between
// translated held-out photos and held-out real art landmarks, under two protocols. Torch-free.

#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/translation/landmark_data.h"

namespace p3d::translation {

struct EvalModel {
  std::string name;           // table row, e.g. "network (full)"
  std::filesystem::path dir;  // a trained model folder
};

struct EvalRow {
  std::string method;
  // Paper protocol: the styles fed to the method are also the FID reference, so a method
  // that copies l_y scores ~0 (the "copy the style" row shows it).
  double fid = 0;
  // Cross-fitted: the held-out caricatures in two halves (a set and its mirror image always
  // in the same half); styles from one half, reference the other, mean of both directions.
  // Copying the style then scores what real unseen art scores.
  double fid_cross = 0;
  // The same two with Ledoit-Wolf shrunk covariances (statistics.h): 20 or 10 reference sets
  // in 32 dimensions give rank-deficient sample covariances.
  double fid_shrunk = 0, fid_cross_shrunk = 0;
  size_t samples = 0;      // translated sets in the paper-protocol row
  double offset = 0;       // mean |l_z - l_x| over the sets (PCA units); 0 = no change
  double follows = 0;      // mean cosine of (l_z - l_x) with the linear offset (l_y - mean)
  bool translates = true;  // false for the reference row (real art, not a translation)
};

struct EvalTable {
  std::vector<EvalRow> rows;
  size_t photos = 0;       // held-out photos used as content
  size_t art = 0;          // held-out art sets (with their mirror images) as style and reference
  size_t art_train = 0;    // real training art (for the reference row)
  size_t half = 0;         // art sets in each cross-fitting half
  int reference_rank = 0;  // rank of the paper-protocol reference covariance (of 32)
  double pca_explained = 0;
};

// `models[0]` fixes the evaluation space (its alignment and PCA) and the held-out split,
// which every model must share. `photos` and `art` are the data the models were trained
// from; held-out samples are picked by id from its metadata. Every held-out photo is
// translated with every held-out art set (and its mirror image) as the style.
EvalTable evaluate_translation(const std::vector<EvalModel>& models,
                               const std::vector<LandmarkSample>& photos,
                               const std::vector<LandmarkSample>& art);

}  // namespace p3d::translation
