#include "pipeline/translation/network.h"

#include <gtest/gtest.h>

namespace p3d::translation {
namespace {

// How much of the input's spread reaches the style code: the code's std across inputs.
double style_code_spread(bool preserve_signal) {
  torch::manual_seed(3);
  TranslationNet net(4, preserve_signal);
  torch::NoGradGuard no_grad;
  const torch::Tensor codes = net->encode_art_style(torch::randn({256, kPcaDim})).mean;
  return codes.std(0).mean().item<double>();
}

TEST(TranslationNet, PreservingInitLetsTheStyleReachTheStyleCode) {
  // Torch's default init: 32 Linear layers shrink the input's effect to almost nothing.
  EXPECT_LT(style_code_spread(false), 1e-3);
  EXPECT_GT(style_code_spread(true), 0.1);
}

TEST(TranslationNet, ShapesOfTheTranslation) {
  TranslationNet net(5, true);
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({3, kPcaDim}), y = torch::randn({3, kPcaDim});
  EXPECT_EQ(net->translate(x, y).sizes(), (std::vector<int64_t>{3, kPcaDim}));
  EXPECT_EQ(net->encode_art_style(y).mean.sizes(), (std::vector<int64_t>{3, kStyleDim}));
  EXPECT_EQ(net->classifier(x).sizes(), (std::vector<int64_t>{3, 5}));
}

}  // namespace
}  // namespace p3d::translation
