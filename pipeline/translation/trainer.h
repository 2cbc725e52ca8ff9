#pragma once
// Training of the landmark translation model: split, alignment, PCA, k-means style classes,
// stage A (photo auto-encoder, L1) and stage B (art branch, six losses). Torch-free header.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "pipeline/translation/landmark_data.h"

namespace p3d::translation {

struct TrainData {
  std::vector<LandmarkSample> photos;  // normal faces, all of them; the split happens inside
  std::vector<LandmarkSample> art;     // artwork landmarks
  nlohmann::json sources;              // description of the files, stored in the metadata
};

struct TrainOptions {
  uint64_t seed = 1;
  // Stage A: photo auto-encoder (its L1 is ~1e-4 after 10). Stage B: 9/16 at the full rate,
  // then linear decay to 0 (the authors' 450 + 350 shape). 150 B epochs scored worse than 60
  // (models/translation/README.md).
  int epochs_a = 10;
  int epochs_b = 60;
  int batch = 32;
  double learning_rate = 5e-4;
  double class_weight = 0.1;  // 0 trains the "without class loss" ablation
  // KL of the style code to N(0, I): the paper's 1. The authors' 10 collapses the code to the
  // prior (KL ~0.03 a dimension), so the output ignores the style.
  double kl_weight = 1.0;
  // Std of the Gaussian instance noise added to every discriminator input (real and
  // translated, whitened PCA units), annealed linearly to 0 over stage B. With a few dozen
  // art sets the discriminator otherwise separates the domains at once and gives the
  // generator no usable gradient.
  double instance_noise = 3.0;
  // Decay of the exponential moving average of the art branch's weights over stage-B steps;
  // the average is what gets saved (0 = the last step's weights). A GAN's last step can be an
  // unlucky snapshot: one run's reconstruction loss jumped 50-fold in its final epoch.
  double generator_ema = 0.99;
  bool preserve_signal_init = true;  // MlpStack::preserve_signal_init; false = torch's default
  int classes = 0;                   // k-means style classes; 0 = min(25, max(2, art samples / 5))
  int synthetic_art = 0;             // synthetic exaggerations of training photos added to the art
  double synthetic_gain_min = 1.5, synthetic_gain_max = 2.5;
  double photo_holdout = 0.1;  // fraction of photos training never sees
  int art_holdout = 10;        // art samples training never sees
  double jitter_px = 4.0;      // uniform per coordinate, in the 512 px frame
  int threads = 1;             // torch threads (tiny matrices: more threads do not help)
};

struct EpochReport {
  char stage = 'A';
  int epoch = 0, epochs = 0;
  double reconstruction = 0;  // stage A: L1 of G_X(E_X(l_x)); stage B: L1 of l_y
  double content = 0, style = 0, kl = 0, adversarial = 0, classification = 0;
  double discriminator = 0, classifier = 0;  // the critics' own losses
  double seconds = 0;                        // since training started
};

struct TrainResult {
  std::vector<EpochReport> epochs;
  double seconds = 0;
  int classes = 0;
};

// Trains and writes model.json + weights.pt into `out_dir` (created). Deterministic for a seed
// and a thread count. Throws p3d::Error(kInvalidArgument) on too little data.
TrainResult train_translation_model(const TrainData& data, const TrainOptions& options,
                                    const std::filesystem::path& out_dir,
                                    const std::function<void(const EpochReport&)>& progress);

}  // namespace p3d::translation
