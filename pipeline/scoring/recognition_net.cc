#include "pipeline/scoring/recognition_net.h"

#include <torch/torch.h>

#include <map>
#include <memory>
#include <string>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/assets.h"
#include "pipeline/tfjs/weights_file.h"
#include "proto/error.h"

namespace p3d::scoring {
namespace {

namespace F = torch::nn::functional;

constexpr int kInput = 150;

// A convolution followed by face-api's scale layer (x * weights + biases), in NCHW.
struct ConvScale {
  torch::Tensor filter, bias, scale, shift;
};

// face-api's residual block: two 3x3 conv-scales; `down` halves the size (first conv stride 2,
// no padding) and the shortcut is a 2x2 average pool, zero-padded to the block's channels.
struct Residual {
  ConvScale conv1, conv2;
  bool down = false;
};

class RecognitionNet {
 public:
  explicit RecognitionNet(const std::map<std::string, torch::Tensor>& w) {
    const auto conv = [&](const std::string& name) {
      const auto at = [&](const std::string& key) {
        const auto it = w.find(name + key);
        if (it == w.end()) {
          throw Error(ErrorCode::kAssetMissing, "face recognition model: no weight " + name + key);
        }
        return it->second.to(torch::kFloat);
      };
      return ConvScale{at("/conv/filters").permute({3, 2, 0, 1}).contiguous(), at("/conv/bias"),
                       at("/scale/weights").view({1, -1, 1, 1}),
                       at("/scale/biases").view({1, -1, 1, 1})};
    };
    stem_ = conv("conv32_down");
    for (const char* name : {"conv32_1", "conv32_2", "conv32_3", "conv64_down", "conv64_1",
                             "conv64_2", "conv64_3", "conv128_down", "conv128_1", "conv128_2",
                             "conv256_down", "conv256_1", "conv256_2", "conv256_down_out"}) {
      const std::string n = name;
      blocks_.push_back({conv(n + "/conv1"), conv(n + "/conv2"), n.find("down") != n.npos});
    }
    const auto fc = w.find("fc");
    if (fc == w.end()) throw Error(ErrorCode::kAssetMissing, "face recognition model: no fc");
    fc_ = fc->second.to(torch::kFloat);
  }

  // x: [1, 3, 150, 150] RGB in [0, 255]. Returns [128].
  torch::Tensor forward(const torch::Tensor& rgb) const {
    const torch::Tensor mean = torch::tensor({122.782f, 117.001f, 104.298f}).view({1, 3, 1, 1});
    torch::Tensor x = (rgb - mean) / 255.0;
    x = torch::relu(apply(stem_, x, 2, 0));
    x = F::max_pool2d(x, F::MaxPool2dFuncOptions(3).stride(2));
    for (const Residual& b : blocks_) x = residual(b, x);
    return x.mean({2, 3}).mm(fc_).reshape({-1});
  }

 private:
  static torch::Tensor apply(const ConvScale& c, const torch::Tensor& x, int64_t stride,
                             int64_t padding) {
    const torch::Tensor y =
        F::conv2d(x, c.filter, F::Conv2dFuncOptions().bias(c.bias).stride(stride).padding(padding));
    return y * c.scale + c.shift;
  }

  static torch::Tensor residual(const Residual& b, const torch::Tensor& x) {
    // 3x3 'same' at stride 1 pads one pixel on every side, as TensorFlow does.
    torch::Tensor out = torch::relu(apply(b.conv1, x, b.down ? 2 : 1, b.down ? 0 : 1));
    out = apply(b.conv2, out, 1, 1);
    torch::Tensor shortcut = x;
    if (b.down) {
      shortcut = F::avg_pool2d(x, F::AvgPool2dFuncOptions(2).stride(2));
      // An odd size leaves the strided conv one row and column short of the pool: face-api
      // appends zeros at the bottom and right.
      const int64_t dh = shortcut.size(2) - out.size(2), dw = shortcut.size(3) - out.size(3);
      if (dh > 0 || dw > 0) out = F::pad(out, F::PadFuncOptions({0, dw, 0, dh}));
      const int64_t extra = out.size(1) - shortcut.size(1);
      if (extra > 0) shortcut = F::pad(shortcut, F::PadFuncOptions({0, 0, 0, 0, 0, extra}));
    }
    return torch::relu(out + shortcut);
  }

  ConvScale stem_;
  std::vector<Residual> blocks_;
  torch::Tensor fc_;
};

const RecognitionNet& network() {
  static const std::unique_ptr<const RecognitionNet> net = [] {
    core::asset_path("faceapi_recognition_bin");  // verifies the shard read from beside it
    return std::make_unique<const RecognitionNet>(
        tfjs::read_weights_file(core::asset_path("faceapi_recognition_json")));
  }();
  return *net;
}

}  // namespace

std::vector<float> recognition_descriptor_rgb(const cv::Mat& rgb150) {
  if (rgb150.type() != CV_32FC3 || rgb150.rows != kInput || rgb150.cols != kInput) {
    throw Error(ErrorCode::kInvalidArgument, "recognition descriptor: expected 150x150 RGB float");
  }
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::from_blob(const_cast<float*>(rgb150.ptr<float>()),
                                           {1, kInput, kInput, 3}, torch::kFloat32)
                              .permute({0, 3, 1, 2})
                              .contiguous();
  const torch::Tensor d = network().forward(x).contiguous();
  return std::vector<float>(d.data_ptr<float>(), d.data_ptr<float>() + d.numel());
}

std::vector<float> recognition_descriptor(const cv::Mat& face) {
  if (face.empty() || face.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "recognition descriptor: expected an 8-bit BGR image");
  }
  cv::Mat resized, rgb;
  cv::resize(face, resized, cv::Size(kInput, kInput), 0, 0,
             face.cols > kInput ? cv::INTER_AREA : cv::INTER_LINEAR);
  cv::cvtColor(resized, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(rgb, CV_32FC3);
  return recognition_descriptor_rgb(rgb);
}

}  // namespace p3d::scoring
