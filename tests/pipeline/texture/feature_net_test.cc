// The state_dict reader and VGG16 against files and expected activations written here by
// Debian's python3-torch (zip and legacy torch.save formats, a small VGG16-shaped network).

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "pipeline/texture/feature_net.h"
#include "pipeline/texture/state_dict.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

namespace fs = std::filesystem;

const char* kScript = R"PY(
import collections, sys, torch
import torch.nn.functional as F
out = sys.argv[1]
torch.manual_seed(0)
idx = [0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28]
widths = [4, 4, 6, 6, 8, 8, 8, 10, 10, 10, 12, 12, 12]
sd = collections.OrderedDict()
c = 3
for i, w in zip(idx, widths):
    sd['features.%d.weight' % i] = torch.randn(w, c, 3, 3) * 0.4
    sd['features.%d.bias' % i] = torch.randn(w) * 0.1
    c = w
sd['classifier.0.weight'] = torch.randn(5, 12)
base = torch.arange(24, dtype=torch.float32)
sd['extra.offset_view'] = base[5:11]                  # shares a storage, with an offset
sd['extra.transposed'] = base[:12].view(3, 4).t()      # non-contiguous strides
sd['extra.count'] = torch.tensor(7, dtype=torch.int64)
torch.save(sd, out + '/zip.pth')
torch.save(sd, out + '/legacy.pth', _use_new_zipfile_serialization=False)
x = torch.rand(1, 3, 40, 36)
mean = torch.tensor([0.485, 0.456, 0.406]).view(1, 3, 1, 1)
std = torch.tensor([0.229, 0.224, 0.225]).view(1, 3, 1, 1)
h = (x - mean) / std
expected = {'input': x}
captured = [0, 2, 5, 7, 10, 12, 14, 21, 28]
pools = [2, 7, 14, 21]
k = 0
for i in idx:
    h = F.relu(F.conv2d(h, sd['features.%d.weight' % i], sd['features.%d.bias' % i], padding=1))
    if i in captured:
        expected['layer%d' % k] = h
        k += 1
    if i in pools:
        h = F.max_pool2d(h, 2, 2)
torch.save(expected, out + '/expected.pth')
)PY";

class TorchFiles : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("p3d_texture_sd_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    std::ofstream(dir_ / "make.py") << kScript;
    const std::string cmd = "/usr/bin/python3 " + (dir_ / "make.py").string() + " " +
                            dir_.string() + " > " + (dir_ / "log.txt").string() + " 2>&1";
    ok_ = std::system(cmd.c_str()) == 0;
  }
  static void TearDownTestSuite() { fs::remove_all(dir_); }
  void SetUp() override {
    if (!ok_) GTEST_SKIP() << "python3-torch could not write the test files";
  }
  static fs::path dir_;
  static bool ok_;
};
fs::path TorchFiles::dir_;
bool TorchFiles::ok_ = false;

TEST_F(TorchFiles, ZipAndLegacyFormatsGiveTheSameTensors) {
  const auto zip = load_state_dict(dir_ / "zip.pth");
  const auto legacy = load_state_dict(dir_ / "legacy.pth");
  ASSERT_EQ(zip.size(), 30u);  // 26 conv tensors + classifier + 3 extras
  ASSERT_EQ(legacy.size(), zip.size());
  for (const auto& [name, t] : zip) {
    ASSERT_TRUE(legacy.count(name)) << name;
    EXPECT_TRUE(torch::equal(t, legacy.at(name))) << name;
  }
  EXPECT_TRUE(torch::equal(zip.at("extra.offset_view"), torch::arange(5, 11, torch::kFloat32)));
  EXPECT_TRUE(torch::equal(zip.at("extra.transposed"),
                           torch::arange(12, torch::kFloat32).view({3, 4}).t()));
  EXPECT_EQ(zip.at("extra.count").scalar_type(), torch::kInt64);
  EXPECT_EQ(zip.at("extra.count").item<int64_t>(), 7);
  EXPECT_EQ(zip.at("features.5.weight").sizes(), (std::vector<int64_t>{6, 4, 3, 3}));
  // A prefix keeps only matching entries.
  EXPECT_EQ(load_state_dict(dir_ / "legacy.pth", "features.").size(), 26u);
}

TEST_F(TorchFiles, Vgg16LayersMatchTorch) {
  const auto expected = load_state_dict(dir_ / "expected.pth");
  for (const char* file : {"zip.pth", "legacy.pth"}) {
    const auto net = load_vgg16(dir_ / file);
    const std::vector<torch::Tensor> layers = net->features(expected.at("input"));
    ASSERT_EQ(layers.size(), 9u);
    for (size_t k = 0; k < layers.size(); ++k) {
      const torch::Tensor& want = expected.at("layer" + std::to_string(k));
      ASSERT_EQ(layers[k].sizes(), want.sizes()) << file << " layer " << k;
      EXPECT_LT((layers[k] - want).abs().max().item<double>(), 1e-4) << file << " layer " << k;
    }
  }
}

TEST_F(TorchFiles, BadFilesAreClearErrors) {
  std::ofstream(dir_ / "junk.pth") << "not a pickle at all";
  EXPECT_THROW(load_state_dict(dir_ / "junk.pth"), Error);
  EXPECT_THROW(load_state_dict(dir_ / "missing.pth"), Error);
  // Truncated zip and legacy files.
  for (const char* name : {"zip.pth", "legacy.pth"}) {
    std::ifstream in(dir_ / name, std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    std::ofstream(dir_ / "cut.pth", std::ios::binary) << bytes.substr(0, bytes.size() / 2);
    EXPECT_THROW(load_state_dict(dir_ / "cut.pth"), Error) << name;
  }
  // A state_dict that is not VGG16.
  try {
    load_vgg16(dir_ / "expected.pth");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("features.0.weight"), std::string::npos) << e.what();
  }
}

TEST(FeatureNet, RandomVgg16HasThePaperLayout) {
  const auto net = random_vgg16(1);
  const auto layers = net->features(torch::rand({1, 3, 32, 32}));
  ASSERT_EQ(layers.size(), 9u);
  int64_t channels = 3;
  for (const auto& l : layers) channels += l.size(1);
  EXPECT_EQ(channels, 2179);  // the STROTSS hypercolumn width
  EXPECT_EQ(layers[8].size(2), 2);
}

TEST(FeatureNet, SoftmaxTransformNormalisesEachLayer) {
  const auto net = with_softmax(random_vgg16(1));
  const torch::Tensor image = torch::rand({1, 3, 16, 16});
  const auto plain = random_vgg16(1)->features(image);
  const auto soft = net->features(image);
  ASSERT_EQ(soft.size(), plain.size());
  for (size_t k = 0; k < soft.size(); ++k) {
    EXPECT_NEAR(soft[k].mean().item<double>(), 1.0, 1e-4);
    const torch::Tensor e = plain[k].exp();
    EXPECT_LT((soft[k] - e / e.mean()).abs().max().item<double>(),
              1e-3 * soft[k].max().item<double>());
  }
}

TEST(FeatureNet, GraphModelLayersAreMultiScaleAndDifferentiable) {
  for (const char* name : {"centernet", "facemesh", "blazeface"}) {
    std::unique_ptr<FeatureNet> net;
    try {
      net = load_graph_features(name);
    } catch (const Error& e) {
      if (e.code() == ErrorCode::kAssetMissing) GTEST_SKIP() << e.what();
      throw;
    }
    EXPECT_EQ(net->name(), name);
    const torch::Tensor image = torch::rand({1, 3, 64, 64}).requires_grad_(true);
    const auto layers = net->features(image);
    ASSERT_GE(layers.size(), 6u) << name;
    EXPECT_EQ(layers.front().size(2), 32) << name;  // stride 2 first
    EXPECT_LE(layers.back().size(2), 8) << name;    // stride 8 or more last
    torch::Tensor sum = torch::zeros({});
    for (const auto& l : layers) {
      EXPECT_EQ(l.dim(), 4);
      sum = sum + l.mean();
    }
    sum.backward();
    EXPECT_GT(image.grad().abs().sum().item<double>(), 0.0) << name;
  }
  // faceres gives its identity descriptor (identity_term.h), not feature maps.
  const auto faceres = load_graph_features("faceres")->features(torch::rand({1, 3, 224, 224}));
  ASSERT_EQ(faceres.size(), 1u);
  EXPECT_EQ(faceres[0].numel(), 1024);
}

}  // namespace
}  // namespace p3d::texture
