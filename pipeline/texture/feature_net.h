#pragma once
// Feature networks whose intermediate activations make STROTSS hypercolumns. Pluggable: the
// paper's VGG16 when the user has torchvision's weights, else graph models shipped with the
// product (see make_feature_net).

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace p3d::texture {

class FeatureNet {
 public:
  virtual ~FeatureNet() = default;
  // image: [1, 3, H, W] RGB in [0, 1]. Returns the chosen layers' activations, each
  // [1, C, h, w]. Differentiable with respect to the image.
  virtual std::vector<torch::Tensor> features(const torch::Tensor& image) const = 0;
  virtual std::string name() const = 0;
};

// An 8-bit BGR image as the networks take it: [1, 3, H, W] RGB in [0, 1] (a copy).
torch::Tensor bgr_to_tensor(const cv::Mat& bgr);
// And back: [1, 3, H, W] RGB (clamped to [0, 1]) as an 8-bit BGR image.
cv::Mat rgb_tensor_to_bgr(const torch::Tensor& image);

// The network a resolved name (texture_stage.h's resolve_feature_net) gives, loaded once per
// process and shared by jobs (features() is const and thread-safe). "+softmax" adds
// with_softmax. Throws p3d::Error as the loaders do; kInvalidArgument for "faceres", the
// identity network.
std::shared_ptr<const FeatureNet> shared_feature_net(const std::string& resolved);

// torchvision's VGG16 ("features.N.weight/bias" of a state_dict, ImageNet input normalisation);
// returns relu1_1, relu1_2, relu2_1, relu2_2, relu3_1, relu3_2, relu3_3, relu4_3, relu5_3 as
// STROTSS does. Channel counts come from the file. Throws p3d::Error naming the file and the
// missing or malformed entry.
std::unique_ptr<FeatureNet> load_vgg16(const std::filesystem::path& state_dict);

// The same layout with random (Kaiming) weights, to measure the paper network's cost here.
std::unique_ptr<FeatureNet> random_vgg16(uint64_t seed);

// Intermediate layers of a TensorFlow.js graph model shipped with the product, run by the tfjs
// runtime: "centernet" (MobileNetV3 object detector), "facemesh" (MediaPipe face mesh) or
// "blazeface" (face detector); "faceres" gives its [1, 1024] identity descriptor instead
// (identity_term.h). Throws p3d::Error for an unknown name or a missing asset.
std::unique_ptr<FeatureNet> load_graph_features(const std::string& name);

// The frozen ImageNet layers of a Keras model shipped by nsfwjs (tfjs/layers_model.h):
// "inception_v3" or "mobilenet_v2", input RGB scaled to [-1, 1] as the Keras ImageNet weights
// were trained; "NAME-unit" feeds RGB in [0, 1] as nsfwjs does; "NAME:LAYER,LAYER,..." reads
// those layers instead of the default set (each must be frozen). Throws p3d::Error for an unknown
// name or layer, a retrained layer or a missing asset.
std::unique_ptr<FeatureNet> load_keras_features(const std::string& name);
// Whether `name` is one that load_keras_features takes.
bool is_keras_feature_net(const std::string& name);

// Wraps a network with the softmax transform of Wang et al. (CVPR 2021): each layer's
// activations F become exp(F) normalised over the layer (all channels and positions), scaled
// by the element count so values stay near 1. Raises the entropy of peaky activations.
std::unique_ptr<FeatureNet> with_softmax(std::unique_ptr<FeatureNet> net);

}  // namespace p3d::texture
