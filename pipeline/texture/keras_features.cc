// ImageNet feature layers of the Keras models that nsfwjs ships (deploy/assets.tsv): only the
// lower layers its NSFW fine-tuning left frozen, which are the weights of the Keras ImageNet
// applications; every layer read here is checked to be frozen at load.

#include <map>

#include "pipeline/core/assets.h"
#include "pipeline/core/comma_list.h"
#include "pipeline/texture/feature_net.h"
#include "pipeline/tfjs/layers_model.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

struct KerasSpec {
  std::string asset;  // asset ids are ASSET_json and ASSET_bin
  std::vector<std::string> layers;
};

// Hypercolumn layers: activations after non-linearities from stride 2 to stride 16, one or two
// per resolution (the VGG recipe of STROTSS). For InceptionV3, the early convolutions plus
// mixed0..mixed3 (1920 channels) cost 70-81 s of texture stage a default job on the three dev
// pairs with style distances 0.37-0.49; this set of 5 (832 channels) 31-37 s and 0.33-0.43,
// identity alike (README, "Presets, speed and quality").
const std::map<std::string, KerasSpec>& keras_specs() {
  static const std::map<std::string, KerasSpec> specs = {
      {"inception_v3",
       {"inception_v3", {"activation_2", "activation_3", "activation_5", "mixed0", "mixed2"}}},
      {"mobilenet_v2",
       {"mobilenet_v2",
        {"Conv1_relu", "block_1_expand_relu", "block_3_expand_relu", "block_6_expand_relu",
         "block_10_expand_relu"}}},
  };
  return specs;
}

class KerasFeatures : public FeatureNet {
 public:
  KerasFeatures(std::string name, std::vector<std::string> layers, bool unit_input,
                std::shared_ptr<const tfjs::LayersModel> model)
      : name_(std::move(name)),
        layers_(std::move(layers)),
        unit_input_(unit_input),
        model_(std::move(model)) {}

  std::vector<torch::Tensor> features(const torch::Tensor& image) const override {
    const auto out = model_->run(unit_input_ ? image : image * 2.0 - 1.0, layers_);
    std::vector<torch::Tensor> maps;
    for (const std::string& layer : layers_) maps.push_back(out.at(layer));
    return maps;
  }
  std::string name() const override { return name_; }

 private:
  std::string name_;
  std::vector<std::string> layers_;
  bool unit_input_;
  std::shared_ptr<const tfjs::LayersModel> model_;
};

// NAME[-unit][:LAYER,LAYER,...] taken apart; `spec` is null for an unknown NAME.
struct ParsedName {
  const KerasSpec* spec = nullptr;
  bool unit_input = false;
  std::vector<std::string> layers;
};

ParsedName parse_name(const std::string& name) {
  ParsedName parsed;
  const size_t colon = name.find(':');
  std::string base = name.substr(0, colon);
  const std::string unit_suffix = "-unit";
  parsed.unit_input =
      base.size() > unit_suffix.size() &&
      base.compare(base.size() - unit_suffix.size(), unit_suffix.size(), unit_suffix) == 0;
  if (parsed.unit_input) base.resize(base.size() - unit_suffix.size());
  const auto it = keras_specs().find(base);
  if (it == keras_specs().end()) return parsed;
  parsed.spec = &it->second;
  parsed.layers = colon == std::string::npos ? it->second.layers
                                             : core::split_comma_list(name.substr(colon + 1));
  return parsed;
}

}  // namespace

bool is_keras_feature_net(const std::string& name) {
  return parse_name(name).spec != nullptr;
}

std::unique_ptr<FeatureNet> load_keras_features(const std::string& name) {
  const ParsedName parsed = parse_name(name);
  if (!parsed.spec) {
    throw Error(ErrorCode::kInvalidArgument,
                "feature network '" + name + "' is unknown (inception_v3, mobilenet_v2)");
  }
  if (parsed.layers.empty()) {
    throw Error(ErrorCode::kInvalidArgument, "feature network '" + name + "': no layers named");
  }
  core::asset_path(parsed.spec->asset + "_bin");  // verifies the checksum
  auto model = tfjs::LayersModel::load(core::asset_path(parsed.spec->asset + "_json"));
  for (const std::string& layer : parsed.layers) {
    if (!model->frozen(layer)) {
      throw Error(ErrorCode::kInvalidArgument,
                  "feature network '" + name + "': layer " + layer +
                      " was retrained by nsfwjs (not an ImageNet layer); use a frozen one");
    }
  }
  return std::make_unique<KerasFeatures>(name, parsed.layers, parsed.unit_input, std::move(model));
}

}  // namespace p3d::texture
