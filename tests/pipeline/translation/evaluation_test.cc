#include "pipeline/translation/evaluation.h"

#include <gtest/gtest.h>

#include <random>

#include "pipeline/translation/trainer.h"

namespace p3d::translation {
namespace {

namespace fs = std::filesystem;

// A random face: a fixed template, scaled about its centre, with per-point noise.
Landmarks random_face(std::mt19937_64& rng, double exaggeration) {
  std::normal_distribution<double> noise(0.0, 3.0);
  Landmarks face(kLandmarkCount);
  for (int i = 0; i < kLandmarkCount; ++i) {
    const double angle = 6.283185307179586 * i / kLandmarkCount;
    // Eyes (36-47) above the mouth (48-59) so the three-point alignment is well posed.
    double x = 80 * std::cos(angle), y = 90 * std::sin(angle);
    if (i >= 36 && i < 42) x = -40 + 10 * std::cos(angle * 6), y = -30;
    if (i >= 42 && i < 48) x = 40 + 10 * std::cos(angle * 6), y = -30;
    if (i >= 48) x = 25 * std::cos(angle * 3), y = 50 + 5 * std::sin(angle * 3);
    face[i] = {256 + exaggeration * x + noise(rng), 256 + exaggeration * y + noise(rng)};
  }
  return face;
}

TEST(Evaluation, RowsMeasureWhatTheyName) {
  std::mt19937_64 rng(11);
  TrainData data;
  for (int i = 0; i < 40; ++i)
    data.photos.push_back({"p" + std::to_string(i), random_face(rng, 1)});
  for (int i = 0; i < 12; ++i) {
    data.art.push_back({"a" + std::to_string(i), random_face(rng, 1.3 + 0.05 * i)});
  }
  TrainOptions options;
  options.epochs_a = 1;
  options.epochs_b = 1;
  options.batch = 8;
  options.art_holdout = 6;
  options.classes = 2;
  const fs::path out = fs::temp_directory_path() / "p3d_translation_eval";
  train_translation_model(data, options, out, nullptr);
  const EvalTable table = evaluate_translation({{"net", out}}, data.photos, data.art);
  fs::remove_all(out);

  EXPECT_EQ(table.photos, 4u);
  EXPECT_EQ(table.art, 12u);  // 6 held out + their mirror images
  EXPECT_EQ(table.art_train, 12u);
  EXPECT_EQ(table.half, 6u);
  EXPECT_EQ(table.reference_rank, 11);  // 12 sets in 32 dimensions
  ASSERT_EQ(table.rows.size(), 5u);
  const EvalRow &real = table.rows[0], &copy = table.rows[1], &none = table.rows[2],
                &linear = table.rows[3], &net = table.rows[4];
  EXPECT_FALSE(real.translates);
  EXPECT_EQ(real.samples, 12u);
  // Copying the style reproduces the paper-protocol reference but not the other half.
  EXPECT_LT(copy.fid, 0.05 * none.fid);
  EXPECT_GT(copy.fid_cross, 10 * copy.fid);
  EXPECT_EQ(none.offset, 0.0);
  EXPECT_NEAR(linear.follows, 1.0, 1e-9);
  EXPECT_GT(linear.offset, 0.0);
  EXPECT_EQ(net.samples, 4u * 12u);
  EXPECT_TRUE(std::isfinite(net.fid) && std::isfinite(net.fid_cross));
}

}  // namespace
}  // namespace p3d::translation
