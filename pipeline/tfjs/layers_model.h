#pragma once
// TensorFlow.js *layers* models (a Keras functional model: model.json with modelTopology and a
// weightsManifest, plus weight files) run with libtorch, for the layers the feature networks
// read. Unlike GraphModel, tensors at the interface are NCHW: its callers are torch code, and
// Keras' channels-last axes are mapped at load time. Layer types: InputLayer, Conv2D,
// DepthwiseConv2D, BatchNormalization, Activation, ReLU, MaxPooling2D, AveragePooling2D,
// ZeroPadding2D, Concatenate, Add; any other type is refused when a requested output needs it.
// run() uses differentiable torch ops only.

#include <torch/torch.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace p3d::tfjs {

struct Layer;

class LayersModel {
 public:
  // Loads model.json and the weight files beside it. Throws p3d::Error naming the file, the
  // layer and what is wrong with it.
  static std::shared_ptr<const LayersModel> load(const std::filesystem::path& model_json);

  // input: [N, C, H, W] float32 for the model's one input. Computes only what `outputs` (layer
  // names) need and returns them, NCHW. Throws p3d::Error(kInvalidArgument) for an unknown
  // layer and for a layer type outside the list above. Thread-safe (const).
  std::map<std::string, torch::Tensor> run(const torch::Tensor& input,
                                           const std::vector<std::string>& outputs) const;

  // Every layer name, in the file's (topological) order.
  std::vector<std::string> layer_names() const;
  // Whether `layer` is marked "trainable": false, as Keras leaves layers that fine-tuning kept
  // as they were. Throws p3d::Error(kInvalidArgument) for an unknown layer.
  bool frozen(const std::string& layer) const;

  LayersModel();
  ~LayersModel();
  LayersModel(const LayersModel&) = delete;
  LayersModel& operator=(const LayersModel&) = delete;

 private:
  const Layer& layer(const std::string& name) const;
  std::vector<std::unique_ptr<Layer>> layers_;  // topological order
  std::map<std::string, int> index_;
};

}  // namespace p3d::tfjs
