#include "pipeline/matting/person_matte.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/assets.h"
#include "pipeline/tfjs/graph_model.h"
#include "proto/error.h"

namespace p3d::matting {
namespace {

// The backbone's input, long side: RVM's authors advise 256-512 px for portraits (their
// downsample ratio table). On the 11 portraits of shared/data/images/content, 512 left
// background blobs (a flag) and clutter beside the body that 384 does not, 256 lost hair
// strands and let haze into the shoulders; the guided-filter refiner brings the matte back
// to the input size either way.
constexpr int kBackboneSide = 384;
// Larger photos are shrunk first: the refiner's cost grows with the input, and the product
// never works above 1024 px.
constexpr int kMaxInputSide = 1024;

// rvm.json's signature names the alpha matte `pha`, node Identity_1. One pass over the frame:
// feeding the recurrent state back for further passes changed the thresholded matte on
// 0.1-0.4 % of the pixels at twice the cost.
const std::string kAlpha = "Identity_1";
const std::vector<std::string> kStates = {"r1i", "r2i", "r3i", "r4i"};

const tfjs::GraphModel& network() {
  static const std::shared_ptr<const tfjs::GraphModel> model = [] {
    core::asset_path("rvm_bin");  // verifies the shard read from beside the json
    return tfjs::GraphModel::load(core::asset_path("rvm_json"));
  }();
  return *model;
}

}  // namespace

MatteRun matte_run(cv::Size size) {
  MatteRun run;
  const int side = std::max(size.width, size.height);
  const double shrink = side > kMaxInputSide ? static_cast<double>(kMaxInputSide) / side : 1.0;
  run.input = cv::Size(std::max(1, static_cast<int>(std::lround(size.width * shrink))),
                       std::max(1, static_cast<int>(std::lround(size.height * shrink))));
  run.downsample_ratio = std::min(
      1.0, static_cast<double>(kBackboneSide) / std::max(run.input.width, run.input.height));
  return run;
}

cv::Mat network_matte(const cv::Mat& rgb01, const MatteRun& run) {
  if (rgb01.type() != CV_32FC3 || rgb01.size() != run.input || !rgb01.isContinuous()) {
    throw Error(ErrorCode::kInvalidArgument, "person matte: expected RGB float at the input size");
  }
  const tfjs::GraphModel& model = network();
  torch::InferenceMode inference;
  std::map<std::string, torch::Tensor> inputs = {
      {"src", torch::from_blob(const_cast<float*>(rgb01.ptr<float>()),
                               {1, rgb01.rows, rgb01.cols, 3}, torch::kFloat32)},
      {"downsample_ratio", torch::tensor(static_cast<float>(run.downsample_ratio))}};
  // No earlier frame: the recurrent states start as zeros, which the graph broadcasts.
  for (const std::string& state : kStates) inputs[state] = torch::zeros({});
  torch::Tensor alpha = model.run(inputs, {kAlpha}).at(kAlpha);
  alpha = alpha.reshape({rgb01.rows, rgb01.cols}).contiguous();
  return cv::Mat(rgb01.rows, rgb01.cols, CV_32F, alpha.data_ptr<float>()).clone();
}

cv::Mat network_input(const cv::Mat& bgr, const MatteRun& run) {
  cv::Mat input = bgr, rgb;
  if (run.input != bgr.size()) cv::resize(bgr, input, run.input, 0, 0, cv::INTER_AREA);
  cv::cvtColor(input, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(rgb, CV_32FC3, 1.0 / 255);
  return rgb;
}

cv::Mat person_matte(const cv::Mat& bgr) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "person matte: expected an 8-bit BGR image");
  }
  const MatteRun run = matte_run(bgr.size());
  cv::Mat alpha = network_matte(network_input(bgr, run), run);
  if (alpha.size() != bgr.size()) cv::resize(alpha, alpha, bgr.size(), 0, 0, cv::INTER_LINEAR);
  return alpha;
}

}  // namespace p3d::matting
