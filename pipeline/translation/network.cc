#include "pipeline/translation/network.h"

namespace p3d::translation {
namespace {

std::vector<torch::Tensor> concat(std::vector<torch::Tensor> a,
                                  const std::vector<torch::Tensor>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

}  // namespace

MlpStackImpl::MlpStackImpl(int in, int out, int blocks, int width) {
  for (int b = 0; b < blocks; ++b) {
    const int block_in = b == 0 ? in : width;
    const int block_out = b == blocks - 1 ? out : width;
    if (b > 0) layers_->push_back(torch::nn::ReLU());
    layers_->push_back(torch::nn::Linear(block_in, width));
    layers_->push_back(torch::nn::Linear(width, block_out));
  }
  register_module("layers", layers_);
}

void MlpStackImpl::preserve_signal_init() {
  torch::NoGradGuard no_grad;
  bool after_relu = false;
  for (const auto& layer : layers_->children()) {
    if (auto* linear = layer->as<torch::nn::LinearImpl>()) {
      const double gain = after_relu ? std::sqrt(2.0) : 1.0;
      linear->weight.normal_(0.0, gain / std::sqrt(double(linear->weight.size(1))));
      linear->bias.zero_();
      after_relu = false;
    } else {
      after_relu = true;
    }
  }
}

torch::Tensor MlpStackImpl::forward(torch::Tensor x) {
  return layers_->forward(x);
}

FcNetImpl::FcNetImpl(const std::vector<int64_t>& sizes) {
  for (size_t i = 0; i + 1 < sizes.size(); ++i) {
    if (i > 0)
      layers_->push_back(torch::nn::LeakyReLU(torch::nn::LeakyReLUOptions().negative_slope(0.2)));
    layers_->push_back(torch::nn::Linear(sizes[i], sizes[i + 1]));
  }
  register_module("layers", layers_);
}

torch::Tensor FcNetImpl::forward(torch::Tensor x) {
  return layers_->forward(x);
}

TranslationNetImpl::TranslationNetImpl(int classes, bool preserve_signal) {
  e_x = register_module("e_x", MlpStack(kPcaDim, kPcaDim, 8));
  g_x = register_module("g_x", MlpStack(kPcaDim, kPcaDim, 8));
  e_yc = register_module("e_yc", MlpStack(kPcaDim, kPcaDim, 8));
  e_ys = register_module("e_ys", MlpStack(kPcaDim, 2 * kStyleDim, 16));
  g_y = register_module("g_y", MlpStack(kPcaDim + kStyleDim, kPcaDim, 8));
  if (preserve_signal) {
    for (MlpStack* stack : {&e_x, &g_x, &e_yc, &e_ys, &g_y}) (*stack)->preserve_signal_init();
  }
  discriminator =
      register_module("discriminator", FcNet(std::vector<int64_t>{kPcaDim, 32, 64, 256, 32, 2}));
  classifier = register_module("classifier",
                               FcNet(std::vector<int64_t>{kPcaDim, 68, 128, 256, 64, classes}));
}

torch::Tensor TranslationNetImpl::encode_photo(torch::Tensor l_x) {
  return l_x + e_x(l_x);
}

torch::Tensor TranslationNetImpl::decode_photo(torch::Tensor c) {
  return c + g_x(c);
}

torch::Tensor TranslationNetImpl::encode_art_content(torch::Tensor l_y) {
  return l_y + e_yc(l_y);
}

StyleCode TranslationNetImpl::encode_art_style(torch::Tensor l_y) {
  const std::vector<torch::Tensor> halves = e_ys(l_y).chunk(2, 1);
  return {halves[0], halves[1]};
}

torch::Tensor TranslationNetImpl::decode_art(torch::Tensor c, torch::Tensor s) {
  return c + g_y(torch::cat({c, s}, 1));
}

torch::Tensor TranslationNetImpl::translate(torch::Tensor l_x, torch::Tensor l_y) {
  return decode_art(encode_photo(l_x), encode_art_style(l_y).mean);
}

std::vector<torch::Tensor> TranslationNetImpl::photo_parameters() {
  return concat(e_x->parameters(), g_x->parameters());
}

std::vector<torch::Tensor> TranslationNetImpl::art_parameters() {
  return concat(concat(e_yc->parameters(), e_ys->parameters()), g_y->parameters());
}

}  // namespace p3d::translation
