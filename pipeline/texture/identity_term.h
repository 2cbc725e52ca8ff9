#pragma once
// The likeness term of the texture loss: the faceres identity descriptor (the network
// `scoring` and face::identity_descriptor compare faces by) of a stylized view against the
// same view rendered with the content texture, as 1 - cosine. Differentiable through faceres
// and the renderer, so the optimiser keeps what makes the person recognisable (the shape of
// eyes, brows, mouth) while the STROTSS terms bring the style.

#include <torch/torch.h>

#include <memory>

#include "pipeline/texture/feature_net.h"

namespace p3d::texture {

// faceres' input side: views are resized to it, as face::identity_descriptor resizes crops.
constexpr int64_t kIdentityInput = 224;

// faceres as a network whose one "layer" is its 1024-d descriptor (loaded once per process,
// shared; thread-safe). Throws p3d::Error(kAssetMissing) without the model.
std::shared_ptr<const FeatureNet> identity_network();

// The Gaussian the term blurs views with before faceres (sigma in pixels of a 256 px view;
// scaled with the view).
constexpr double kIdentityBlur = 1.5;

// image: [1, 3, H, W] RGB in [0, 1], the face filling most of the square as the views frame it.
// Returns the [1024] descriptor of its luminance blurred by kIdentityBlur, differentiable with
// respect to the image.
torch::Tensor identity_descriptor(const FeatureNet& faceres, const torch::Tensor& image);

// 1 - cos(descriptor(image), target): 0 for the same identity, 1 for unrelated descriptors.
torch::Tensor identity_loss(const FeatureNet& faceres, const torch::Tensor& image,
                            const torch::Tensor& target);

}  // namespace p3d::texture
