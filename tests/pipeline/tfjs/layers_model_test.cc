// The Keras layers runtime on a small model written here: each layer type against a plain
// loop over NHWC arrays as Keras defines it (TF 'same' padding with the extra row at the end,
// averages that skip padding, folded batch norms), frozen flags, and the errors. The real models
// are checked against @tensorflow/tfjs by tests/node/tfjs_parity.mjs.

#include "pipeline/tfjs/layers_model.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "proto/error.h"

namespace p3d::tfjs {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json layer(const std::string& type, const std::string& name, json config,
           const std::vector<std::string>& inputs, bool frozen = true) {
  config["name"] = name;
  config["trainable"] = !frozen;
  json inbound = json::array();
  if (!inputs.empty()) {
    json refs = json::array();
    for (const auto& i : inputs) refs.push_back({i, 0, 0, json::object()});
    inbound.push_back(refs);
  }
  return {{"name", name}, {"class_name", type}, {"config", config}, {"inbound_nodes", inbound}};
}

// Input [1, 5, 6, 2] (NHWC). conv: 3x3 stride 2 'same' (rows padded 1 + 1, columns 0 + 1), no
// bias, then bn, then relu6. pool: 3x3 stride 1 'same' average of the input. pad + max: zero
// padding then a 2x2 max pool. sum: conv branch + a 1x1 conv of the max branch. dense: a type
// the runtime does not run, on a trainable layer.
struct TinyModel {
  fs::path dir;
  torch::Tensor kernel, gamma, beta, mean, var, k1;

  TinyModel() {
    dir = fs::temp_directory_path() / ("p3d_layers_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    torch::manual_seed(3);
    kernel = torch::randn({3, 3, 2, 4});
    gamma = torch::rand({4}) + 0.5;
    beta = torch::randn({4});
    mean = torch::randn({4});
    var = torch::rand({4}) + 0.2;
    k1 = torch::randn({1, 1, 2, 4});
    json layers = json::array();
    layers.push_back({{"name", "in"},
                      {"class_name", "InputLayer"},
                      {"config", {{"batch_input_shape", {nullptr, 5, 6, 2}}, {"name", "in"}}},
                      {"inbound_nodes", json::array()}});
    layers.push_back(layer("Conv2D", "conv",
                           {{"kernel_size", {3, 3}},
                            {"strides", {2, 2}},
                            {"padding", "same"},
                            {"use_bias", false},
                            {"activation", "linear"}},
                           {"in"}));
    layers.push_back(
        layer("BatchNormalization", "bn", {{"axis", 3}, {"epsilon", 0.001}}, {"conv"}));
    layers.push_back(layer("ReLU", "relu6", {{"max_value", 6.0}}, {"bn"}));
    layers.push_back(layer("AveragePooling2D", "pool",
                           {{"pool_size", {3, 3}}, {"strides", {1, 1}}, {"padding", "same"}},
                           {"in"}));
    layers.push_back(layer("ZeroPadding2D", "pad", {{"padding", {{1, 0}, {0, 0}}}}, {"in"}));
    layers.push_back(
        layer("MaxPooling2D", "max", {{"pool_size", {2, 2}}, {"padding", "valid"}}, {"pad"}));
    layers.push_back(layer("Conv2D", "proj",
                           {{"kernel_size", {1, 1}}, {"padding", "valid"}, {"use_bias", false}},
                           {"max"}));
    layers.push_back(layer("Add", "sum", json::object(), {"relu6", "proj"}));
    layers.push_back(layer("Concatenate", "cat", {{"axis", -1}}, {"pool", "in"}));
    layers.push_back(layer("Dense", "dense", {{"units", 3}}, {"sum"}, /*frozen=*/false));

    // Weights: float32, except the kernel, stored uint8-quantised as nsfwjs stores its models.
    std::string data;
    json specs = json::array();
    const auto add_float = [&](const std::string& name, const torch::Tensor& t) {
      const torch::Tensor c = t.contiguous();
      data.append(static_cast<const char*>(c.data_ptr()), c.numel() * sizeof(float));
      specs.push_back({{"name", name}, {"shape", c.sizes().vec()}, {"dtype", "float32"}});
    };
    const double qmin = kernel.min().item<double>(),
                 qscale = (kernel.max().item<double>() - qmin) / 255;
    const torch::Tensor q = ((kernel - qmin) / qscale).round().clamp(0, 255).to(torch::kUInt8);
    kernel = q.to(torch::kFloat) * qscale + qmin;  // what the runtime must read back
    data.append(static_cast<const char*>(q.contiguous().data_ptr()), q.numel());
    specs.push_back({{"name", "conv/kernel"},
                     {"shape", kernel.sizes().vec()},
                     {"dtype", "float32"},
                     {"quantization", {{"dtype", "uint8"}, {"min", qmin}, {"scale", qscale}}}});
    add_float("bn/gamma", gamma);
    add_float("bn/beta", beta);
    add_float("bn/moving_mean", mean);
    add_float("bn/moving_variance", var);
    add_float("proj/kernel", k1);
    std::ofstream(dir / "weights.bin", std::ios::binary) << data;
    const json root = {
        {"format", "layers-model"},
        {"modelTopology",
         {{"model_config",
           {{"class_name", "Model"}, {"config", {{"name", "tiny"}, {"layers", layers}}}}}}},
        {"weightsManifest", {{{"paths", {"weights.bin"}}, {"weights", specs}}}}};
    std::ofstream(dir / "model.json") << root.dump();
  }
  ~TinyModel() { fs::remove_all(dir); }
};

// Keras' convolution over NHWC with TF padding, written out.
torch::Tensor reference_conv(const torch::Tensor& x, const torch::Tensor& k, int stride,
                             int pad_top, int pad_left, int out_h, int out_w) {
  torch::Tensor y = torch::zeros({out_h, out_w, k.size(3)});
  for (int oy = 0; oy < out_h; ++oy)
    for (int ox = 0; ox < out_w; ++ox)
      for (int ky = 0; ky < k.size(0); ++ky)
        for (int kx = 0; kx < k.size(1); ++kx) {
          const int iy = oy * stride + ky - pad_top, ix = ox * stride + kx - pad_left;
          if (iy < 0 || ix < 0 || iy >= x.size(0) || ix >= x.size(1)) continue;
          y[oy][ox] += x[iy][ix].matmul(k[ky][kx]);
        }
  return y;
}

torch::Tensor nhwc(const torch::Tensor& nchw) {
  return nchw[0].permute({1, 2, 0});
}

class LayersModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_ = LayersModel::load(tiny_.dir / "model.json");
    torch::manual_seed(5);
    x_ = torch::randn({5, 6, 2});  // H, W, C
  }
  std::map<std::string, torch::Tensor> run(const std::vector<std::string>& outputs) {
    return model_->run(x_.permute({2, 0, 1}).unsqueeze(0), outputs);
  }
  TinyModel tiny_;
  std::shared_ptr<const LayersModel> model_;
  torch::Tensor x_;
};

TEST_F(LayersModelTest, ConvolutionWithSamePaddingAndTheFoldedBatchNorm) {
  const auto out = run({"bn", "relu6"});
  // 'same' at stride 2: 5 rows -> 3 (1 padded above, 1 below), 6 columns -> 3 (0 left, 1 right).
  const torch::Tensor conv = reference_conv(x_, tiny_.kernel, 2, 1, 0, 3, 3);
  const torch::Tensor bn =
      (conv - tiny_.mean) / (tiny_.var + 0.001).sqrt() * tiny_.gamma + tiny_.beta;
  ASSERT_EQ(out.at("bn").sizes(), (std::vector<int64_t>{1, 4, 3, 3}));
  EXPECT_TRUE(torch::allclose(nhwc(out.at("bn")), bn, 1e-4, 1e-4));
  EXPECT_TRUE(torch::allclose(nhwc(out.at("relu6")), bn.clamp(0, 6), 1e-4, 1e-4));
}

TEST_F(LayersModelTest, AveragePoolingSkipsThePadding) {
  const torch::Tensor pool = nhwc(run({"pool"}).at("pool"));
  ASSERT_EQ(pool.sizes(), (std::vector<int64_t>{5, 6, 2}));
  // A corner averages the 4 pixels inside the image, an edge 6, the middle 9.
  EXPECT_TRUE(torch::allclose(
      pool[0][0], x_.slice(0, 0, 2).slice(1, 0, 2).mean(std::vector<int64_t>{0, 1}), 1e-5));
  EXPECT_TRUE(torch::allclose(
      pool[0][3], x_.slice(0, 0, 2).slice(1, 2, 5).mean(std::vector<int64_t>{0, 1}), 1e-5));
  EXPECT_TRUE(torch::allclose(
      pool[2][2], x_.slice(0, 1, 4).slice(1, 1, 4).mean(std::vector<int64_t>{0, 1}), 1e-5));
}

TEST_F(LayersModelTest, PaddingMaxPoolConcatenateAndAdd) {
  const auto out = run({"max", "cat", "sum", "relu6"});
  // One zero row on top: 6 x 6, pooled to 3 x 3.
  const torch::Tensor padded = torch::cat({torch::zeros({1, 6, 2}), x_}, 0);
  const torch::Tensor max = nhwc(out.at("max"));
  ASSERT_EQ(max.sizes(), (std::vector<int64_t>{3, 3, 2}));
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x)
      EXPECT_TRUE(torch::allclose(max[y][x], std::get<0>(padded.slice(0, 2 * y, 2 * y + 2)
                                                             .slice(1, 2 * x, 2 * x + 2)
                                                             .reshape({4, 2})
                                                             .max(0))));
  const torch::Tensor cat = nhwc(out.at("cat"));
  ASSERT_EQ(cat.size(2), 4);
  EXPECT_TRUE(torch::equal(cat.slice(2, 2, 4), x_));
  const torch::Tensor proj = reference_conv(max, tiny_.k1, 1, 0, 0, 3, 3);
  EXPECT_TRUE(torch::allclose(nhwc(out.at("sum")), nhwc(out.at("relu6")) + proj, 1e-4, 1e-4));
}

TEST_F(LayersModelTest, ComputesOnlyWhatTheOutputsNeedAndGradientsFlow) {
  // "dense" is not a type the runtime runs; asking for layers below it is fine, for it is not.
  EXPECT_NO_THROW(run({"sum"}));
  EXPECT_THROW(run({"dense"}), Error);
  EXPECT_THROW(run({"nowhere"}), Error);
  // The convolution lives on inside its batch norm only.
  EXPECT_THROW(run({"conv"}), Error);
  const torch::Tensor input = x_.permute({2, 0, 1}).unsqueeze(0).clone().requires_grad_(true);
  model_->run(input, {"sum"}).at("sum").sum().backward();
  EXPECT_GT(input.grad().abs().sum().item<double>(), 0.0);
}

TEST_F(LayersModelTest, FrozenFlagsAndNames) {
  EXPECT_TRUE(model_->frozen("conv"));
  EXPECT_TRUE(model_->frozen("sum"));
  EXPECT_FALSE(model_->frozen("dense"));
  EXPECT_THROW(model_->frozen("nowhere"), Error);
  const auto names = model_->layer_names();
  ASSERT_EQ(names.size(), 11u);
  EXPECT_EQ(names.front(), "in");
  EXPECT_EQ(names.back(), "dense");
}

TEST(LayersModel, MissingOrBrokenFilesAreAssetErrors) {
  try {
    LayersModel::load("/nonexistent/model.json");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kAssetMissing);
  }
  const fs::path dir = fs::temp_directory_path() / ("p3d_layers_bad_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "model.json")
      << R"({"modelTopology": {"model_config": {"class_name": "Model"}}})";
  EXPECT_THROW(LayersModel::load(dir / "model.json"), Error);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace p3d::tfjs
