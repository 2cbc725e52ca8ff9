// The ImageNet feature networks of nsfwjs as the texture stage loads them (installed assets):
// the default layer sets, the input scaling variants, and the refusal of retrained layers.

#include <gtest/gtest.h>

#include "pipeline/texture/feature_net.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

std::vector<int64_t> channels(const std::vector<torch::Tensor>& maps) {
  std::vector<int64_t> c;
  for (const auto& m : maps) c.push_back(m.size(1));
  return c;
}

torch::Tensor test_image() {
  torch::manual_seed(11);
  return torch::rand({1, 3, 96, 96});
}

TEST(KerasFeatures, InceptionV3ReadsEarlyConvolutionsMixed0AndMixed2) {
  torch::NoGradGuard no_grad;
  const auto net = load_keras_features("inception_v3");
  EXPECT_EQ(net->name(), "inception_v3");
  const auto maps = net->features(test_image());
  EXPECT_EQ(channels(maps), (std::vector<int64_t>{32, 64, 192, 256, 288}));
  // Strides 2 (valid convolutions) down to 8.
  EXPECT_EQ(maps.front().size(2), 45);
  EXPECT_EQ(maps.back().size(2), 9);
  for (const auto& m : maps) EXPECT_GE(m.min().item<double>(), 0.0);  // after ReLUs
  // nsfwjs' own input scaling feeds other values through the same weights.
  const auto unit = load_keras_features("inception_v3-unit")->features(test_image());
  EXPECT_GT((unit[3] - maps[3]).abs().max().item<double>(), 0.1);
}

TEST(KerasFeatures, MobileNetV2ReadsExpansionsUpToBlock10) {
  torch::NoGradGuard no_grad;
  const auto maps = load_keras_features("mobilenet_v2")->features(test_image());
  EXPECT_EQ(channels(maps), (std::vector<int64_t>{32, 96, 144, 192, 384}));
  for (const auto& m : maps) EXPECT_LE(m.max().item<double>(), 6.0);  // ReLU6
}

TEST(KerasFeatures, ChosenLayersMustBeFrozenImageNetLayers) {
  const auto two = load_keras_features("inception_v3:activation_3,mixed1");
  EXPECT_EQ(two->features(test_image()).size(), 2u);
  try {
    load_keras_features("inception_v3:activation_56");  // conv2d_56 onwards were retrained
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("retrained"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_keras_features("mobilenet_v2:block_11_expand_relu"), Error);
  EXPECT_THROW(load_keras_features("inception_v3:no_such_layer"), Error);
  EXPECT_THROW(load_keras_features("resnet50"), Error);
  EXPECT_TRUE(is_keras_feature_net("mobilenet_v2-unit"));
  EXPECT_FALSE(is_keras_feature_net("centernet"));
}

TEST(KerasFeatures, GradientsReachTheImage) {
  const torch::Tensor image = test_image().requires_grad_(true);
  const auto maps = load_keras_features("mobilenet_v2")->features(image);
  maps.back().mean().backward();
  EXPECT_GT(image.grad().abs().sum().item<double>(), 0.0);
}

}  // namespace
}  // namespace p3d::texture
