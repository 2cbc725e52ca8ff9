#include "pipeline/translation/landmark_translator.h"

#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "pipeline/translation/model_files.h"
#include "pipeline/translation/trainer.h"
#include "proto/error.h"
#include "tests/pipeline/translation/synthetic_faces.h"

namespace p3d::translation {
namespace {

namespace fs = std::filesystem;

const fs::path kShared = fs::path(P3D_SOURCE_DIR) / ".." / "shared" / "data" / "landmarks";

std::string read_bytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

double bbox_side(const Landmarks& points) {
  double lo_x = 1e9, hi_x = -1e9, lo_y = 1e9, hi_y = -1e9;
  for (const Point2& p : points) {
    lo_x = std::min(lo_x, p[0]);
    hi_x = std::max(hi_x, p[0]);
    lo_y = std::min(lo_y, p[1]);
    hi_y = std::max(hi_y, p[1]);
  }
  return std::max(hi_x - lo_x, hi_y - lo_y);
}

TEST(LandmarkTranslator, ScaleZeroReturnsTheContentLandmarks) {
  const LandmarkTranslator translator(kModelDir);
  std::mt19937_64 rng(1);
  const Landmarks content = face_in_image(rng), style = face_in_image(rng, 1.6);
  const Landmarks same = translator.translate(content, style, 0.0);
  const Landmarks same_linear = translator.translate_linear(content, style, 0.0);
  for (int i = 0; i < kLandmarkCount; ++i) {
    EXPECT_EQ(same[i], content[i]);
    EXPECT_EQ(same_linear[i], content[i]);
  }
}

TEST(LandmarkTranslator, CommittedModelGivesFinitePointsNearTheFace) {
  const LandmarkTranslator translator(kModelDir);
  EXPECT_GE(translator.class_count(), 2);
  std::mt19937_64 rng(2);
  const Landmarks content = face_in_image(rng), style = face_in_image(rng, 1.6);
  const Landmarks translated = translator.translate(content, style, 1.0);
  const Landmarks doubled = translator.translate(content, style, 2.0);
  const double side = bbox_side(content);
  double moved = 0;
  for (int i = 0; i < kLandmarkCount; ++i) {
    ASSERT_TRUE(std::isfinite(translated[i][0]) && std::isfinite(translated[i][1]));
    const double d = std::hypot(translated[i][0] - content[i][0], translated[i][1] - content[i][1]);
    EXPECT_LT(d, 0.5 * side) << "landmark " << i << " left the face";
    moved += d / kLandmarkCount;
    // k = 2 doubles the offset of k = 1.
    EXPECT_NEAR(doubled[i][0] - content[i][0], 2 * (translated[i][0] - content[i][0]), 1e-9);
  }
  EXPECT_GT(moved, 0.002 * side);  // the network does change the shape
  // The translation is deterministic.
  EXPECT_EQ(translator.translate(content, style, 1.0), translated);
}

TEST(LandmarkTranslator, LinearBaselineAddsTheStyleOffsetInTheAlignedFrame) {
  const LandmarkTranslator translator(kModelDir);
  std::mt19937_64 rng(3);
  const Landmarks content = face_in_image(rng);
  // The mean face itself as the style: no offset, so l_z = l_x.
  const Landmarks unchanged = translator.translate_linear(content, translator.mean_face(), 1.0);
  for (int i = 0; i < kLandmarkCount; ++i) {
    EXPECT_NEAR(unchanged[i][0], content[i][0], 1e-9);
    EXPECT_NEAR(unchanged[i][1], content[i][1], 1e-9);
  }
}

TEST(LandmarkTranslator, RejectsBadInput) {
  const LandmarkTranslator translator(kModelDir);
  std::mt19937_64 rng(4);
  const Landmarks face = face_in_image(rng);
  EXPECT_THROW(translator.translate(face, face, 2.5), Error);
  EXPECT_THROW(translator.translate(face, face, -0.1), Error);
  EXPECT_THROW(translator.translate(Landmarks(10), face), Error);
  Landmarks broken = face;
  broken[3][0] = std::nan("");
  EXPECT_THROW(translator.translate(face, broken), Error);
  try {
    LandmarkTranslator missing(fs::temp_directory_path() / "p3d_no_such_model");
    FAIL() << "loaded a missing model";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kAssetMissing);
  }
}

TEST(Training, ShortRunReducesTheReconstructionLossAndIsReproducible) {
  const TrainData data = synthetic_train_data(5, 48, 8, 1.5, 0.1);
  TrainOptions options;
  options.seed = 9;
  options.epochs_a = 8;
  options.epochs_b = 2;
  options.batch = 8;
  options.art_holdout = 2;
  options.classes = 2;
  const fs::path out = fs::temp_directory_path() / "p3d_translation_train";
  std::vector<EpochReport> seen;
  const TrainResult result =
      train_translation_model(data, options, out, [&](const EpochReport& r) { seen.push_back(r); });
  ASSERT_EQ(result.epochs.size(), 10u);
  EXPECT_EQ(seen.size(), 10u);
  EXPECT_LT(result.epochs[7].reconstruction, 0.8 * result.epochs[0].reconstruction);
  EXPECT_EQ(result.epochs[9].stage, 'B');
  EXPECT_TRUE(std::isfinite(result.epochs[9].reconstruction));

  const ModelGeometry model = read_model_geometry(out / kModelJson);
  EXPECT_EQ(model.metadata.at("split").at("art_held_out").size(), 2u);
  EXPECT_EQ(model.metadata.at("split").at("photo_held_out").size(), 5u);
  const LandmarkTranslator first(out);
  const Landmarks a = first.translate(data.photos[0].points, data.art[0].points);
  // Same seed, same data: the same model.
  const fs::path again = out / "again";
  train_translation_model(data, options, again, nullptr);
  const LandmarkTranslator second(again);
  EXPECT_EQ(second.translate(data.photos[0].points, data.art[0].points), a);
  for (const char* file : {kModelJson, kWeightsFile}) {
    EXPECT_EQ(read_bytes(out / file), read_bytes(again / file)) << file << " differs";
  }
  fs::remove_all(out);
}

}  // namespace
}  // namespace p3d::translation
