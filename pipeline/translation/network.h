#pragma once
// The multi-modal landmark translation network with explicit disentanglement, shaped as the
// authors' code (DESIGN-NOTES section 2). Every input and output is a 32-d whitened PCA
// coefficient vector. Included only by the translation sources that run tensors.

#include <torch/torch.h>

namespace p3d::translation {

constexpr int kPcaDim = 32;    // landmark representation
constexpr int kStyleDim = 16;  // style code

// A stack of MLP blocks: each block is Linear(in, width) -> Linear(width, out) with no
// activation inside; ReLU between blocks, none after the last.
class MlpStackImpl : public torch::nn::Module {
 public:
  MlpStackImpl(int in, int out, int blocks, int width = 64);
  // Re-draws the weights with std gain / sqrt(fan_in) (gain sqrt(2) after a ReLU, else 1) and
  // zero biases. Torch's default (std 1 / sqrt(3 fan_in)) shrinks the signal by sqrt(3) per
  // Linear: through the 32 Linear layers of E_Y^S the input's effect on the code is ~1e-8,
  // so the style code starts (and tends to stay) independent of the style.
  void preserve_signal_init();
  torch::Tensor forward(torch::Tensor x);

 private:
  torch::nn::Sequential layers_;
};
TORCH_MODULE(MlpStack);

// A plain FC network (discriminator, classifier): Linear layers of the given sizes with
// LeakyReLU(0.2) between.
class FcNetImpl : public torch::nn::Module {
 public:
  explicit FcNetImpl(const std::vector<int64_t>& sizes);
  torch::Tensor forward(torch::Tensor x);

 private:
  torch::nn::Sequential layers_;
};
TORCH_MODULE(FcNet);

struct StyleCode {
  torch::Tensor mean;     // used as the code at test time
  torch::Tensor log_var;  // for the KL term and the reparameterised sample
};

class TranslationNetImpl : public torch::nn::Module {
 public:
  // `preserve_signal`: MlpStack::preserve_signal_init on every stack (training's default).
  explicit TranslationNetImpl(int classes, bool preserve_signal = false);

  // Photo branch: content code with a residual to the input, decoder with a residual to it.
  torch::Tensor encode_photo(torch::Tensor l_x);  // E_X
  torch::Tensor decode_photo(torch::Tensor c);    // G_X
  // Art branch.
  torch::Tensor encode_art_content(torch::Tensor l_y);         // E_Y^C
  StyleCode encode_art_style(torch::Tensor l_y);               // E_Y^S
  torch::Tensor decode_art(torch::Tensor c, torch::Tensor s);  // G_Y, input 48-d
  // Test-time translation: G_Y(E_X(l_x), mean of E_Y^S(l_y)).
  torch::Tensor translate(torch::Tensor l_x, torch::Tensor l_y);

  // Parameters of each optimiser group.
  std::vector<torch::Tensor> photo_parameters();
  std::vector<torch::Tensor> art_parameters();

  MlpStack e_x{nullptr}, g_x{nullptr}, e_yc{nullptr}, e_ys{nullptr}, g_y{nullptr};
  FcNet discriminator{nullptr};  // least-squares GAN, 32-32-64-256-32-2
  FcNet classifier{nullptr};     // 32-68-128-256-64-classes
};
TORCH_MODULE(TranslationNet);

}  // namespace p3d::translation
