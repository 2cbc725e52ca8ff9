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

// Each channel of [1, C, H, W] blurred by a Gaussian of `sigma` pixels (edges replicated).
torch::Tensor blur_channels(const torch::Tensor& image, double sigma) {
  const torch::Tensor k = gaussian_kernel(sigma);
  const int64_t r = (k.size(0) - 1) / 2;
  torch::Tensor planes = image.transpose(0, 1);  // channels as a batch of one-channel images
  planes = F::pad(planes, F::PadFuncOptions({r, r, r, r}).mode(torch::kReplicate));
  planes = F::conv2d(planes, k.view({1, 1, 1, -1}));
  planes = F::conv2d(planes, k.view({1, 1, -1, 1}));
  return planes.transpose(0, 1);
}

// What the term looks at: luminance low-passed, chroma low-passed more. Adversarial gradients
// of a recognition network live in colour and in the finest pixels: at full colour and
// resolution the term painted pink and green speckle that raised faceres' cosine more than it
// kept the face. Luminance alone cannot see that a face has been repainted in another colour
// (a grey photo in Picasso's ochre, a face in Van Gogh's yellow), which faceres and the score
// do see: 3 of 36 dev pairs kept less than 0.9 of the photo texture's cosine, and more weight
// did not help. Chroma blurred beyond luminance can shift a region's colour but not paint
// speckle finer than its blur.
torch::Tensor what_the_term_sees(const torch::Tensor& image) {
  const double pixel = static_cast<double>(image.size(-1)) / 256.0;
  const torch::Tensor rgb_to_y = torch::tensor({0.299f, 0.587f, 0.114f}).view({1, 3, 1, 1});
  const torch::Tensor y = (image * rgb_to_y).sum(1, true).expand({-1, 3, -1, -1});
  return blur_channels(y.narrow(1, 0, 1), kIdentityBlur * pixel).expand({-1, 3, -1, -1}) +
         blur_channels(image - y, kIdentityChromaBlur * pixel);
}

}  // namespace

torch::Tensor identity_descriptor(const FeatureNet& faceres, const torch::Tensor& image) {
  if (image.dim() != 4 || image.size(0) != 1 || image.size(1) != 3) {
    throw Error(ErrorCode::kInternal, "identity descriptor: expected a [1, 3, H, W] image");
  }
  const torch::Tensor input = F::interpolate(
      what_the_term_sees(image), F::InterpolateFuncOptions()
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
