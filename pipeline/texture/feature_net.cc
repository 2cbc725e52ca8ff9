// VGG16 feature layers as torchvision lays them out, and the softmax transform.

#include <array>
#include <map>
#include <memory>
#include <mutex>

#include <opencv2/imgproc.hpp>

#include "pipeline/texture/feature_net.h"
#include "pipeline/texture/state_dict.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

namespace F = torch::nn::functional;

// Indices of the 13 convolutions in torchvision's vgg16().features, and which ReLUs STROTSS
// reads (relu1_1 ... relu5_3 without relu4_1, relu4_2, relu5_1, relu5_2).
constexpr std::array<int, 13> kConvIndex = {0, 2, 5, 7, 10, 12, 14, 17, 19, 21, 24, 26, 28};
constexpr std::array<bool, 13> kCaptured = {true,  true,  true, true,  true,  true, true,
                                            false, false, true, false, false, true};
// A 2x2 max-pool follows these convolutions (the last of each block but the fifth).
constexpr std::array<bool, 13> kPoolAfter = {false, true,  false, true,  false, false, true,
                                             false, false, true,  false, false, false};

class Vgg16 : public FeatureNet {
 public:
  Vgg16(std::vector<torch::Tensor> weights, std::vector<torch::Tensor> biases, std::string name)
      : weights_(std::move(weights)), biases_(std::move(biases)), name_(std::move(name)) {}

  std::vector<torch::Tensor> features(const torch::Tensor& image) const override {
    const torch::Tensor mean = torch::tensor({0.485f, 0.456f, 0.406f}).view({1, 3, 1, 1});
    const torch::Tensor std = torch::tensor({0.229f, 0.224f, 0.225f}).view({1, 3, 1, 1});
    torch::Tensor x = (image - mean) / std;
    std::vector<torch::Tensor> out;
    for (size_t i = 0; i < weights_.size(); ++i) {
      x = torch::relu(
          F::conv2d(x, weights_[i], F::Conv2dFuncOptions().bias(biases_[i]).padding(1)));
      if (kCaptured[i]) out.push_back(x);
      if (kPoolAfter[i]) x = F::max_pool2d(x, F::MaxPool2dFuncOptions(2).stride(2));
    }
    return out;
  }
  std::string name() const override { return name_; }

 private:
  std::vector<torch::Tensor> weights_, biases_;
  std::string name_;
};

class Softmaxed : public FeatureNet {
 public:
  explicit Softmaxed(std::unique_ptr<FeatureNet> net) : net_(std::move(net)) {}
  std::vector<torch::Tensor> features(const torch::Tensor& image) const override {
    std::vector<torch::Tensor> layers = net_->features(image);
    for (torch::Tensor& f : layers) {
      // exp(F - max) / mean(exp(F - max)) = softmax over the layer times its element count.
      const torch::Tensor e = (f - f.max().detach()).exp();
      f = e / e.mean();
    }
    return layers;
  }
  std::string name() const override { return net_->name() + "+softmax"; }

 private:
  std::unique_ptr<FeatureNet> net_;
};

}  // namespace

torch::Tensor bgr_to_tensor(const cv::Mat& bgr) {
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(rgb, CV_32FC3, 1.0 / 255.0);
  return torch::from_blob(rgb.data, {1, rgb.rows, rgb.cols, 3}, torch::kFloat32)
      .permute({0, 3, 1, 2})
      .clone();
}

cv::Mat rgb_tensor_to_bgr(const torch::Tensor& image) {
  const torch::Tensor hwc =
      (image[0].permute({1, 2, 0}).clamp(0.0, 1.0) * 255.0).round().to(torch::kUInt8).contiguous();
  cv::Mat rgb(static_cast<int>(hwc.size(0)), static_cast<int>(hwc.size(1)), CV_8UC3,
              hwc.data_ptr());
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

std::shared_ptr<const FeatureNet> shared_feature_net(const std::string& resolved) {
  static std::mutex mutex;
  static std::map<std::string, std::shared_ptr<const FeatureNet>> cache;
  std::lock_guard<std::mutex> lock(mutex);
  if (const auto it = cache.find(resolved); it != cache.end()) return it->second;
  std::string base = resolved;
  const std::string suffix = "+softmax";
  const bool softmax = base.size() > suffix.size() &&
                       base.compare(base.size() - suffix.size(), suffix.size(), suffix) == 0;
  if (softmax) base.resize(base.size() - suffix.size());
  if (base == "faceres") {
    throw Error(ErrorCode::kInvalidArgument,
                "feature network 'faceres' is the identity network, not a style network");
  }
  std::unique_ptr<FeatureNet> net;
  if (base.rfind("vgg16:", 0) == 0) {
    net = load_vgg16(base.substr(6));
  } else if (base == "vgg16-random") {
    net = random_vgg16(0);
  } else if (is_keras_feature_net(base)) {
    net = load_keras_features(base);
  } else {
    net = load_graph_features(base);
  }
  if (softmax) net = with_softmax(std::move(net));
  std::shared_ptr<const FeatureNet> shared = std::move(net);
  cache[resolved] = shared;
  return shared;
}

std::unique_ptr<FeatureNet> load_vgg16(const std::filesystem::path& file) {
  const std::map<std::string, torch::Tensor> dict = load_state_dict(file, "features.");
  std::vector<torch::Tensor> weights, biases;
  int64_t channels = 3;
  for (int index : kConvIndex) {
    const std::string w = "features." + std::to_string(index) + ".weight";
    const std::string b = "features." + std::to_string(index) + ".bias";
    const auto wi = dict.find(w), bi = dict.find(b);
    if (wi == dict.end() || bi == dict.end()) {
      throw Error(ErrorCode::kInvalidArgument, "weights file " + file.string() +
                                                   ": not torchvision's VGG16 (no " +
                                                   (wi == dict.end() ? w : b) + ")");
    }
    const torch::Tensor& wt = wi->second;
    const torch::Tensor& bt = bi->second;
    if (wt.dim() != 4 || wt.size(1) != channels || wt.size(2) != 3 || wt.size(3) != 3 ||
        bt.dim() != 1 || bt.size(0) != wt.size(0) || !wt.is_floating_point() ||
        !bt.is_floating_point()) {
      throw Error(ErrorCode::kInvalidArgument, "weights file " + file.string() + ": " + w +
                                                   " has an unexpected shape for VGG16");
    }
    channels = wt.size(0);
    weights.push_back(wt.to(torch::kFloat32));
    biases.push_back(bt.to(torch::kFloat32));
  }
  return std::make_unique<Vgg16>(std::move(weights), std::move(biases),
                                 "vgg16:" + file.filename().string());
}

std::unique_ptr<FeatureNet> random_vgg16(uint64_t seed) {
  constexpr std::array<int64_t, 13> kWidth = {64,  64,  128, 128, 256, 256, 256,
                                              512, 512, 512, 512, 512, 512};
  torch::Generator gen = at::detail::createCPUGenerator(seed);
  std::vector<torch::Tensor> weights, biases;
  int64_t channels = 3;
  for (int64_t width : kWidth) {
    const double std = std::sqrt(2.0 / (channels * 9.0));
    weights.push_back(at::normal(0.0, std, {width, channels, 3, 3}, gen));
    biases.push_back(torch::zeros({width}));
    channels = width;
  }
  return std::make_unique<Vgg16>(std::move(weights), std::move(biases), "vgg16-random");
}

std::unique_ptr<FeatureNet> with_softmax(std::unique_ptr<FeatureNet> net) {
  return std::make_unique<Softmaxed>(std::move(net));
}

}  // namespace p3d::texture
