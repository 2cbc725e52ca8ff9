#include "pipeline/texture/identity_term.h"

#include <cmath>

#include "proto/error.h"

namespace p3d::texture {

namespace F = torch::nn::functional;

std::shared_ptr<const FeatureNet> identity_network() {
  static const std::shared_ptr<const FeatureNet> net = load_graph_features("faceres");
  return net;
}

namespace {

// Normalised 1-D Gaussian of `sigma` pixels, radius 3 sigma.
torch::Tensor gaussian_kernel(double sigma) {
  const int64_t radius = static_cast<int64_t>(std::ceil(3.0 * sigma));
  const torch::Tensor x = torch::arange(-radius, radius + 1, torch::kFloat32);
  const torch::Tensor k = torch::exp(-x * x / (2.0 * sigma * sigma));
  return k / k.sum();
}

// What the term looks at: luminance, low-passed. Adversarial gradients of a recognition
// network live in colour and in the finest pixels; without these two steps the term painted
// pink and green speckle that raised faceres' cosine more than it kept the face.
torch::Tensor luminance_low_pass(const torch::Tensor& image) {
  const torch::Tensor rgb_to_y = torch::tensor({0.299f, 0.587f, 0.114f}).view({1, 3, 1, 1});
  torch::Tensor y = (image * rgb_to_y).sum(1, true);
  const double sigma = kIdentityBlur * static_cast<double>(image.size(-1)) / 256.0;
  const torch::Tensor k = gaussian_kernel(sigma);
  const int64_t r = (k.size(0) - 1) / 2;
  y = F::pad(y, F::PadFuncOptions({r, r, r, r}).mode(torch::kReplicate));
  y = F::conv2d(y, k.view({1, 1, 1, -1}));
  y = F::conv2d(y, k.view({1, 1, -1, 1}));
  return y.expand({-1, 3, -1, -1});
}

}  // namespace

torch::Tensor identity_descriptor(const FeatureNet& faceres, const torch::Tensor& image) {
  if (image.dim() != 4 || image.size(0) != 1 || image.size(1) != 3) {
    throw Error(ErrorCode::kInternal, "identity descriptor: expected a [1, 3, H, W] image");
  }
  const torch::Tensor input = F::interpolate(
      luminance_low_pass(image), F::InterpolateFuncOptions()
                                     .size(std::vector<int64_t>{kIdentityInput, kIdentityInput})
                                     .mode(torch::kBilinear)
                                     .align_corners(false));
  const std::vector<torch::Tensor> layers = faceres.features(input);
  if (layers.size() != 1 || layers[0].numel() != 1024) {
    throw Error(ErrorCode::kInternal, "identity descriptor: faceres gave no 1024-d descriptor");
  }
  return layers[0].reshape({-1});
}

torch::Tensor identity_loss(const FeatureNet& faceres, const torch::Tensor& image,
                            const torch::Tensor& target) {
  const torch::Tensor d = identity_descriptor(faceres, image);
  return 1.0 - F::cosine_similarity(d.unsqueeze(0), target.reshape({1, -1}),
                                    F::CosineSimilarityFuncOptions().dim(1).eps(1e-8))
                   .squeeze(0);
}

}  // namespace p3d::texture
