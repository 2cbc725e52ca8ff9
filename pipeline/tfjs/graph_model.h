#pragma once
// TensorFlow.js graph models (model.json + weight shards) run with libtorch. Tensors at the
// interface are NHWC float32 as TensorFlow defines them; internally convolutions run in NCHW with
// weights prepared once at load time. run() uses differentiable torch ops only, so gradients flow
// from any requested node back to the inputs; callers that need no gradients set their own
// torch::NoGradGuard. Conditionals (tf.cond exported as Switch/Merge) follow TensorFlow's
// dead-tensor rule: only the branch taken runs.

#include <torch/torch.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace p3d::tfjs {

struct Node;

class GraphModel {
 public:
  // Loads model.json and the weight files beside it. Throws p3d::Error naming the file or op.
  static std::shared_ptr<const GraphModel> load(const std::filesystem::path& model_json);

  // inputs: placeholder name -> float32 NHWC tensor. outputs: node names ("Identity_2" or
  // "Identity_2:0"); empty = the model's outputs (signature outputs, else graph sinks).
  // Thread-safe (const, no shared mutable state): several workers may run one model at once.
  std::map<std::string, torch::Tensor> run(const std::map<std::string, torch::Tensor>& inputs,
                                           const std::vector<std::string>& outputs = {}) const;

  std::vector<std::string> input_names() const;
  std::vector<std::string> output_names() const;
  std::vector<std::string> node_names() const;  // every node, so callers can read features
  std::string op_of(const std::string& node) const;

  GraphModel();
  ~GraphModel();
  GraphModel(const GraphModel&) = delete;
  GraphModel& operator=(const GraphModel&) = delete;

 private:
  std::vector<std::unique_ptr<Node>> nodes_;  // topological order
  std::map<std::string, int> index_;          // node name -> position in nodes_
  std::vector<std::string> inputs_;
  std::vector<std::string> outputs_;
};

}  // namespace p3d::tfjs
