// Feature layers of the tfjs graph models that ship with the product. The layer lists follow
// the VGG recipe: activations after non-linearities, a few per resolution, from stride 2 down
// to stride 16, skipping the coarsest (few pixels at view size).

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <map>

#include <nlohmann/json.hpp>

#include "pipeline/core/assets.h"
#include "pipeline/texture/feature_net.h"
#include "pipeline/tfjs/graph_model.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

struct GraphSpec {
  std::string asset;  // asset ids are ASSET_json and ASSET_bin
  double scale;       // model input = rgb01 * scale + offset, as @vladmandic/human feeds it
  double offset;
  std::vector<std::string> layers;
};

const std::map<std::string, GraphSpec>& graph_specs() {
  static const std::map<std::string, GraphSpec> specs = {
      {"centernet",
       {"centernet",
        255.0,
        0.0,
        {"tower_0/MobilenetV3/Conv/hard_swish/mul_1",
         "tower_0/MobilenetV3/expanded_conv_1/expand/Relu",
         "tower_0/MobilenetV3/expanded_conv_2/expand/Relu",
         "tower_0/MobilenetV3/expanded_conv_4/expand/Relu",
         "tower_0/MobilenetV3/expanded_conv_6/expand/hard_swish/mul_1",
         "tower_0/MobilenetV3/expanded_conv_8/expand/hard_swish/mul_1",
         "tower_0/MobilenetV3/expanded_conv_11/expand/hard_swish/mul_1"}}},
      {"facemesh",
       {"facemesh",
        1.0,
        0.0,
        {"StatefulPartitionedCall/model_1/p_re_lu_2/Relu",
         "StatefulPartitionedCall/model_1/p_re_lu_3/Relu",
         "StatefulPartitionedCall/model_1/p_re_lu_5/Relu",
         "StatefulPartitionedCall/model_1/p_re_lu_8/Relu",
         "StatefulPartitionedCall/model_1/p_re_lu_11/Relu",
         "StatefulPartitionedCall/model_1/p_re_lu_14/Relu"}}},
      {"blazeface",
       {"blazeface",
        2.0,
        -1.0,
        {"StatefulPartitionedCall/functional_1/re_lu/Relu",
         "StatefulPartitionedCall/functional_1/re_lu_5/Relu",
         "StatefulPartitionedCall/functional_1/re_lu_9/Relu",
         "StatefulPartitionedCall/functional_1/re_lu_13/Relu",
         "StatefulPartitionedCall/functional_1/re_lu_18/Relu",
         "StatefulPartitionedCall/functional_1/re_lu_22/Relu"}}},
      // Not a style network: its one output is the identity descriptor (identity_term.h).
      {"faceres", {"faceres", 255.0, 0.0, {"global_pooling/Mean"}}},
  };
  return specs;
}

class GraphFeatures : public FeatureNet {
 public:
  GraphFeatures(std::string name, GraphSpec spec, std::shared_ptr<const tfjs::GraphModel> model)
      : name_(std::move(name)), spec_(std::move(spec)), model_(std::move(model)) {
    input_ = model_->input_names().at(0);
  }

  std::vector<torch::Tensor> features(const torch::Tensor& image) const override {
    const torch::Tensor nhwc = (image * spec_.scale + spec_.offset).permute({0, 2, 3, 1});
    const auto out = model_->run({{input_, nhwc.contiguous()}}, spec_.layers);
    std::vector<torch::Tensor> layers;
    for (const std::string& layer : spec_.layers) {
      const torch::Tensor& t = out.at(layer);
      layers.push_back(t.dim() == 4 ? t.permute({0, 3, 1, 2}) : t);  // pooled outputs are [1, C]
    }
    return layers;
  }
  std::string name() const override { return name_; }

 private:
  std::string name_;
  GraphSpec spec_;
  std::shared_ptr<const tfjs::GraphModel> model_;
  std::string input_;
};

// The models declare a fixed input size (their detection heads need it), but the layers read
// here are fully convolutional, so views of any size may go in. Loads a copy of model.json
// whose placeholder accepts any height and width, with the weight paths made absolute so the
// shards are still read from the assets directory.
std::shared_ptr<const tfjs::GraphModel> load_any_size(const std::filesystem::path& model_json) {
  namespace fs = std::filesystem;
  nlohmann::json root;
  try {
    std::ifstream in(model_json);
    root = nlohmann::json::parse(in);
    for (auto& node : root.at("modelTopology").at("node")) {
      if (node.value("op", "") != "Placeholder") continue;
      auto& dims = node["attr"]["shape"]["shape"]["dim"];
      for (size_t d = 1; d < 3 && d < dims.size(); ++d) dims[d]["size"] = "-1";
    }
    for (auto& group : root.at("weightsManifest")) {
      for (auto& path : group.at("paths")) {
        path = (model_json.parent_path() / path.get<std::string>()).string();
      }
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorCode::kAssetMissing, "feature network: " + model_json.string() +
                                              " is not a graph model (" + e.what() + ")");
  }
  static std::atomic<int> counter{0};
  const fs::path copy = fs::temp_directory_path() / ("p3d-features-" + std::to_string(::getpid()) +
                                                     "-" + std::to_string(counter++) + ".json");
  std::ofstream(copy) << root.dump();
  try {
    auto model = tfjs::GraphModel::load(copy);
    fs::remove(copy);
    return model;
  } catch (...) {
    fs::remove(copy);
    throw;
  }
}

}  // namespace

std::unique_ptr<FeatureNet> load_graph_features(const std::string& name) {
  const auto it = graph_specs().find(name);
  if (it == graph_specs().end()) {
    throw Error(
        ErrorCode::kInvalidArgument,
        "feature network '" + name + "' is unknown (centernet, facemesh, blazeface, faceres)");
  }
  // asset_path verifies checksums; the weights are read from beside model.json.
  core::asset_path(it->second.asset + "_bin");
  auto model = load_any_size(core::asset_path(it->second.asset + "_json"));
  if (model->input_names().size() != 1) {
    throw Error(ErrorCode::kInternal, "feature network " + name + ": expected one input");
  }
  return std::make_unique<GraphFeatures>(name, it->second, std::move(model));
}

}  // namespace p3d::texture
