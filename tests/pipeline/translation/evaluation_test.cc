#include "pipeline/translation/evaluation.h"

#include <gtest/gtest.h>

#include "pipeline/translation/trainer.h"
#include "tests/pipeline/translation/synthetic_faces.h"

namespace p3d::translation {
namespace {

namespace fs = std::filesystem;

TEST(Evaluation, RowsMeasureWhatTheyName) {
  const TrainData data = synthetic_train_data(11, 40, 12, 1.3, 0.05);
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
