#include "pipeline/tfjs/layers_model.h"

#include <array>
#include <functional>
#include <limits>

#include <nlohmann/json.hpp>

#include "pipeline/tfjs/tf_conventions.h"
#include "proto/error.h"

namespace p3d::tfjs {

using Json = nlohmann::json;
using Tensors = std::vector<torch::Tensor>;

struct Layer {
  std::string name;
  std::string type;
  bool frozen = false;
  std::vector<int> inputs;
  std::function<torch::Tensor(const Tensors&)> fn;  // empty for the input layer
  std::string unsupported;                          // why this layer cannot run ("" = it can)
  // A convolution whose one consumer, a batch norm, absorbed it: its own output is not kept.
  std::string folded_into;
};

namespace {

namespace F = torch::nn::functional;

[[noreturn]] void invalid(const std::string& what) {
  throw Error(ErrorCode::kInvalidArgument, "tfjs layers model: " + what);
}

// Spatial padding of a Keras "valid"/"same" window on an [N, C, H, W] input: top, bottom, left,
// right.
std::array<int64_t, 4> window_pads(const std::string& padding, int64_t h, int64_t w,
                                   const std::array<int64_t, 2>& k, const std::array<int64_t, 2>& s,
                                   const std::array<int64_t, 2>& d) {
  std::array<int64_t, 4> p{0, 0, 0, 0};
  if (padding == "same") {
    same_pad(h, k[0], s[0], d[0], p[0], p[1]);
    same_pad(w, k[1], s[1], d[1], p[2], p[3]);
  }
  return p;
}

torch::Tensor pad_hw(const torch::Tensor& x, const std::array<int64_t, 4>& p, double value) {
  return F::pad(x, F::PadFuncOptions({p[2], p[3], p[0], p[1]}).value(value));
}

std::array<int64_t, 2> pair_of(const Json& config, const char* key, int64_t fallback) {
  if (!config.contains(key) || config[key].is_null()) return {fallback, fallback};
  const Json& v = config[key];
  if (v.is_number()) return {v.get<int64_t>(), v.get<int64_t>()};
  return {v.at(0).get<int64_t>(), v.at(1).get<int64_t>()};
}

// A Keras channels-last axis as the NCHW axis.
int64_t nchw_axis(int64_t axis) {
  if (axis == -1 || axis == 3) return 1;
  if (axis == 1 || axis == 2) return axis + 1;
  invalid("axis " + std::to_string(axis) + " is not a spatial or channel axis");
}

std::function<torch::Tensor(const torch::Tensor&)> activation_fn(const std::string& name) {
  if (name == "linear") return [](const torch::Tensor& x) { return x; };
  if (name == "relu") return [](const torch::Tensor& x) { return torch::relu(x); };
  if (name == "relu6") return [](const torch::Tensor& x) { return x.clamp(0, 6); };
  if (name == "sigmoid") return [](const torch::Tensor& x) { return torch::sigmoid(x); };
  if (name == "tanh") return [](const torch::Tensor& x) { return torch::tanh(x); };
  return {};
}

class WeightTable {
 public:
  explicit WeightTable(std::map<std::string, torch::Tensor> weights)
      : weights_(std::move(weights)) {}
  torch::Tensor get(const std::string& layer, const std::string& what) const {
    const auto it = weights_.find(layer + "/" + what);
    if (it == weights_.end()) fail_model("layer '" + layer + "' has no weight " + what);
    return it->second.to(torch::kFloat);
  }
  bool has(const std::string& layer, const std::string& what) const {
    return weights_.count(layer + "/" + what) > 0;
  }

 private:
  std::map<std::string, torch::Tensor> weights_;
};

// A convolution as torch runs it: OIHW weight (groups for depthwise), optional bias, window.
struct Conv {
  torch::Tensor weight, bias;
  int64_t groups = 1;
  std::array<int64_t, 2> kernel{1, 1}, stride{1, 1}, dilation{1, 1};
  std::string padding = "valid";
  std::function<torch::Tensor(const torch::Tensor&)> activation;

  torch::Tensor operator()(const torch::Tensor& input) const {
    torch::Tensor x = input;
    const auto p = window_pads(padding, x.size(2), x.size(3), kernel, stride, dilation);
    std::vector<int64_t> pad{p[0], p[2]};
    if (p[0] != p[1] || p[2] != p[3]) {
      x = pad_hw(x, p, 0.0);
      pad = {0, 0};
    }
    return activation(torch::conv2d(x, weight, bias, {stride[0], stride[1]}, pad,
                                    {dilation[0], dilation[1]}, groups));
  }
};

Conv make_conv(const Json& c, const std::string& name, const std::string& type,
               const WeightTable& w) {
  Conv conv;
  conv.kernel = pair_of(c, "kernel_size", 1);
  conv.stride = pair_of(c, "strides", 1);
  conv.dilation = pair_of(c, "dilation_rate", 1);
  conv.padding = c.value("padding", "valid");
  if (conv.padding != "valid" && conv.padding != "same")
    invalid(name + ": padding " + conv.padding);
  if (c.value("data_format", "channels_last") != "channels_last")
    invalid(name + ": only channels_last is supported");
  conv.activation = activation_fn(c.value("activation", "linear"));
  if (!conv.activation) invalid(name + ": activation " + c.value("activation", ""));
  if (type == "DepthwiseConv2D") {
    // [kh, kw, in, mult] -> [in * mult, 1, kh, kw]; output channel c * mult + m as in TF.
    const torch::Tensor k = w.get(name, "depthwise_kernel");
    conv.groups = k.size(2);
    conv.weight = k.permute({2, 3, 0, 1}).reshape({-1, 1, k.size(0), k.size(1)}).contiguous();
  } else {
    conv.weight = w.get(name, "kernel").permute({3, 2, 0, 1}).contiguous();  // HWIO -> OIHW
  }
  if (c.value("use_bias", true)) conv.bias = w.get(name, "bias");
  return conv;
}

// Keras BatchNormalization at inference: per-channel scale and shift.
std::pair<torch::Tensor, torch::Tensor> batch_norm_affine(const Json& c, const std::string& name,
                                                          const WeightTable& w) {
  const torch::Tensor mean = w.get(name, "moving_mean");
  const torch::Tensor var = w.get(name, "moving_variance");
  const double eps = c.value("epsilon", 1e-3);
  torch::Tensor scale = (var + eps).rsqrt();
  if (c.value("scale", true)) scale = scale * w.get(name, "gamma");
  torch::Tensor shift = -mean * scale;
  if (c.value("center", true)) shift = shift + w.get(name, "beta");
  return {scale, shift};
}

torch::Tensor pool(const torch::Tensor& x, const Json& c, bool max) {
  const auto k = pair_of(c, "pool_size", 2);
  auto s = pair_of(c, "strides", 0);
  if (s[0] == 0) s = k;  // Keras: strides default to the pool size
  const auto p = window_pads(c.value("padding", "valid"), x.size(2), x.size(3), k, s, {1, 1});
  const bool padded = p[0] + p[1] + p[2] + p[3] > 0;
  if (max) {
    const torch::Tensor in = padded ? pad_hw(x, p, -std::numeric_limits<double>::infinity()) : x;
    return torch::max_pool2d(in, {k[0], k[1]}, {s[0], s[1]});
  }
  const torch::Tensor mean =
      torch::avg_pool2d(padded ? pad_hw(x, p, 0.0) : x, {k[0], k[1]}, {s[0], s[1]});
  if (!padded) return mean;
  // TF averages over the window's pixels inside the image only.
  const torch::Tensor inside =
      torch::avg_pool2d(pad_hw(torch::ones({1, 1, x.size(2), x.size(3)}, x.options()), p, 0.0),
                        {k[0], k[1]}, {s[0], s[1]});
  return mean / inside;
}

// The executor of one layer, or "" with the reason in `unsupported`.
std::function<torch::Tensor(const Tensors&)> make_layer(const std::string& type, const Json& c,
                                                        const std::string& name,
                                                        const WeightTable& w,
                                                        std::string& unsupported) {
  if (type == "Conv2D" || type == "DepthwiseConv2D") {
    const Conv conv = make_conv(c, name, type, w);
    return [conv](const Tensors& in) { return conv(in[0]); };
  }
  if (type == "BatchNormalization") {
    if (nchw_axis(c.value("axis", -1)) != 1) invalid(name + ": batch norm over a spatial axis");
    const auto [scale, shift] = batch_norm_affine(c, name, w);
    const torch::Tensor a = scale.view({1, -1, 1, 1}), b = shift.view({1, -1, 1, 1});
    return [a, b](const Tensors& in) { return in[0] * a + b; };
  }
  if (type == "Activation") {
    auto f = activation_fn(c.value("activation", ""));
    if (!f) invalid(name + ": activation " + c.value("activation", ""));
    return [f](const Tensors& in) { return f(in[0]); };
  }
  if (type == "ReLU") {
    const double slope = c.value("negative_slope", 0.0), threshold = c.value("threshold", 0.0);
    if (slope != 0.0 || threshold != 0.0) invalid(name + ": ReLU with a slope or threshold");
    if (!c.contains("max_value") || c["max_value"].is_null()) {
      return [](const Tensors& in) { return torch::relu(in[0]); };
    }
    const double top = c["max_value"].get<double>();
    return [top](const Tensors& in) { return in[0].clamp(0.0, top); };
  }
  if (type == "MaxPooling2D" || type == "AveragePooling2D") {
    const bool max = type == "MaxPooling2D";
    return [c, max](const Tensors& in) { return pool(in[0], c, max); };
  }
  if (type == "ZeroPadding2D") {
    const Json& p = c.at("padding");
    const std::array<int64_t, 4> pads =
        p.is_number()
            ? std::array<int64_t, 4>{p.get<int64_t>(), p.get<int64_t>(), p.get<int64_t>(),
                                     p.get<int64_t>()}
            : std::array<int64_t, 4>{p.at(0).at(0).get<int64_t>(), p.at(0).at(1).get<int64_t>(),
                                     p.at(1).at(0).get<int64_t>(), p.at(1).at(1).get<int64_t>()};
    return [pads](const Tensors& in) { return pad_hw(in[0], pads, 0.0); };
  }
  if (type == "Concatenate") {
    const int64_t axis = nchw_axis(c.value("axis", -1));
    return [axis](const Tensors& in) { return torch::cat(in, axis); };
  }
  if (type == "Add") {
    return [](const Tensors& in) {
      torch::Tensor sum = in[0];
      for (size_t i = 1; i < in.size(); ++i) sum = sum + in[i];
      return sum;
    };
  }
  unsupported = "layer type " + type + " is not supported";
  return {};
}

}  // namespace

LayersModel::LayersModel() = default;
LayersModel::~LayersModel() = default;

std::shared_ptr<const LayersModel> LayersModel::load(const std::filesystem::path& model_json) {
  const std::string file = model_json.string();
  const Json root = read_model_json(model_json);
  torch::NoGradGuard no_grad;
  auto model = std::make_shared<LayersModel>();
  try {
    const Json& config = root.at("modelTopology").at("model_config");
    if (config.at("class_name") != "Model" && config.at("class_name") != "Functional") {
      fail_model(file + ": not a Keras functional model");
    }
    const WeightTable weights(read_weights(root.at("weightsManifest"), model_json.parent_path()));
    const Json& layers = config.at("config").at("layers");
    // First the graph: names, inputs, and who reads each layer.
    std::vector<std::vector<int>> consumers(layers.size());
    for (const Json& l : layers) {
      auto layer = std::make_unique<Layer>();
      layer->name = l.at("name").get<std::string>();
      layer->type = l.at("class_name").get<std::string>();
      const Json& c = l.at("config");
      layer->frozen = c.contains("trainable") && c["trainable"] == false;
      const Json& inbound = l.at("inbound_nodes");
      if (inbound.size() > 1) fail_model(file + ": layer '" + layer->name + "' is shared");
      if (!inbound.empty()) {
        for (const Json& ref : inbound.at(0)) {
          const auto it = model->index_.find(ref.at(0).get<std::string>());
          if (it == model->index_.end()) {
            fail_model(file + ": layer '" + layer->name + "' comes before its input");
          }
          layer->inputs.push_back(it->second);
          consumers[it->second].push_back(static_cast<int>(model->layers_.size()));
        }
      }
      if (layer->type != "InputLayer" && layer->inputs.empty()) {
        fail_model(file + ": layer '" + layer->name + "' has no input");
      }
      model->index_[layer->name] = static_cast<int>(model->layers_.size());
      model->layers_.push_back(std::move(layer));
    }
    // Then the executors. A convolution without activation whose one reader is a batch norm
    // folds into it: one convolution instead of a convolution and an elementwise pass, forward
    // and backward.
    for (size_t i = 0; i < layers.size(); ++i) {
      Layer& layer = *model->layers_[i];
      const Json& c = layers[i].at("config");
      const bool conv = layer.type == "Conv2D" || layer.type == "DepthwiseConv2D";
      if (conv && consumers[i].size() == 1 && c.value("activation", "linear") == "linear" &&
          model->layers_[consumers[i][0]]->type == "BatchNormalization") {
        layer.folded_into = model->layers_[consumers[i][0]]->name;
        continue;
      }
      if (layer.type == "BatchNormalization" &&
          !model->layers_[layer.inputs[0]]->folded_into.empty()) {
        const Layer& source = *model->layers_[layer.inputs[0]];
        Conv folded =
            make_conv(layers[layer.inputs[0]].at("config"), source.name, source.type, weights);
        const auto [scale, shift] = batch_norm_affine(c, layer.name, weights);
        folded.weight = (folded.weight * scale.view({-1, 1, 1, 1})).contiguous();
        folded.bias = folded.bias.defined() ? folded.bias * scale + shift : shift;
        layer.inputs = source.inputs;
        layer.fn = [folded](const Tensors& in) { return folded(in[0]); };
        continue;
      }
      if (layer.type != "InputLayer") {
        layer.fn = make_layer(layer.type, c, layer.name, weights, layer.unsupported);
      }
    }
  } catch (const Json::exception& e) {
    fail_model(file + " is malformed: " + e.what());
  }
  return model;
}

const Layer& LayersModel::layer(const std::string& name) const {
  const auto it = index_.find(name);
  if (it == index_.end()) invalid("no layer '" + name + "'");
  return *layers_[it->second];
}

std::vector<std::string> LayersModel::layer_names() const {
  std::vector<std::string> names;
  for (const auto& l : layers_) names.push_back(l->name);
  return names;
}

bool LayersModel::frozen(const std::string& name) const {
  return layer(name).frozen;
}

std::map<std::string, torch::Tensor> LayersModel::run(
    const torch::Tensor& input, const std::vector<std::string>& outputs) const {
  if (input.dim() != 4) invalid("the input must be [N, C, H, W]");
  // Which layers the outputs need, walking back from them.
  std::vector<bool> needed(layers_.size(), false);
  std::vector<int> stack;
  for (const std::string& name : outputs) {
    const Layer& l = layer(name);
    if (!l.folded_into.empty()) {
      invalid("layer '" + name + "' is folded into its batch norm '" + l.folded_into +
              "'; read that layer");
    }
    stack.push_back(index_.at(name));
  }
  while (!stack.empty()) {
    const int i = stack.back();
    stack.pop_back();
    if (needed[i]) continue;
    needed[i] = true;
    for (int j : layers_[i]->inputs) stack.push_back(j);
  }
  std::vector<torch::Tensor> values(layers_.size());
  for (size_t i = 0; i < layers_.size(); ++i) {
    if (!needed[i]) continue;
    const Layer& l = *layers_[i];
    if (!l.fn) {
      if (l.type != "InputLayer") invalid("layer '" + l.name + "': " + l.unsupported);
      values[i] = input;
      continue;
    }
    Tensors in;
    for (int j : l.inputs) in.push_back(values[j]);
    try {
      values[i] = l.fn(in);
    } catch (const c10::Error& e) {
      invalid("layer '" + l.name + "' failed: " + e.what_without_backtrace());
    }
  }
  std::map<std::string, torch::Tensor> out;
  for (const std::string& name : outputs) out[name] = values[index_.at(name)];
  return out;
}

}  // namespace p3d::tfjs
