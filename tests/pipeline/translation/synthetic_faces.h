#pragma once
// Test support for the translation tests: landmark sets made from the committed mean face.

#include <filesystem>
#include <random>
#include <string>

#include "pipeline/translation/landmark_data.h"
#include "pipeline/translation/model_files.h"
#include "pipeline/translation/trainer.h"

namespace p3d::translation {

inline const std::filesystem::path kModelDir =
    std::filesystem::path(P3D_SOURCE_DIR) / "models" / "translation";

// The committed mean face moved into some image: scaled, shifted, slightly perturbed;
// `exaggeration` scales its offsets from the face centre (above 1: a caricature).
inline Landmarks face_in_image(std::mt19937_64& rng, double exaggeration = 1.0) {
  const ModelGeometry model = read_model_geometry(kModelDir / kModelJson);
  std::normal_distribution<double> noise(0.0, 4.0);
  Landmarks face(kLandmarkCount);
  for (int i = 0; i < kLandmarkCount; ++i) {
    for (int a = 0; a < 2; ++a) {
      const double offset = model.mean_face[i][a] - 256.0;
      face[i][a] = 300.0 + 0.8 * (exaggeration * offset + noise(rng));
    }
  }
  return face;
}

// Training data of `photos` normal faces ("p0", ...) and `art` caricatures ("a0", ...), the
// i-th exaggerated by first_exaggeration + i * step.
inline TrainData synthetic_train_data(uint64_t seed, int photos, int art, double first_exaggeration,
                                      double step) {
  std::mt19937_64 rng(seed);
  TrainData data;
  for (int i = 0; i < photos; ++i)
    data.photos.push_back({"p" + std::to_string(i), face_in_image(rng)});
  for (int i = 0; i < art; ++i) {
    data.art.push_back(
        {"a" + std::to_string(i), face_in_image(rng, first_exaggeration + i * step)});
  }
  return data;
}

}  // namespace p3d::translation
