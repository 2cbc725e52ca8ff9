// Test helper for tests/node/tfjs_parity.mjs: feeds one photo to a graph model or a layers model
// with our runtime and writes the input tensor and every output as raw little-endian float32
// (NHWC, as tfjs holds them), plus a JSON manifest, so the node script can feed the identical
// input to @tensorflow/tfjs and compare.
//
// usage: tfjs_parity_tool MODEL SIZE SCALE OFFSET OUT_DIR IMAGE...
//   MODEL = asset name ("facemesh" = asset facemesh_json, checksum verified): a graph model's
//   outputs; or NAME@LAYER,LAYER,... : those layers of the layers model NAME
//   writes OUT_DIR/<k>/ for the k-th image; input = RGB photo resized to SIZE x SIZE, value * SCALE
//   + OFFSET (the model's normalisation)

#include <torch/torch.h>

#include <filesystem>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/assets.h"
#include "pipeline/core/comma_list.h"
#include "pipeline/core/image_io.h"
#include "pipeline/tfjs/graph_model.h"
#include "pipeline/tfjs/layers_model.h"
#include "proto/error.h"

namespace {

void write_raw(const std::filesystem::path& file, const torch::Tensor& t) {
  torch::Tensor c = t.to(torch::kFloat).contiguous();
  std::ofstream out(file, std::ios::binary);
  out.write(static_cast<const char*>(c.data_ptr()), c.numel() * sizeof(float));
  if (!out) throw std::runtime_error("cannot write " + file.string());
}

nlohmann::json entry(const std::string& name, const torch::Tensor& t, const std::string& file) {
  return {{"name", name}, {"shape", t.sizes().vec()}, {"file", file}};
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 7) {
    std::cerr << "usage: tfjs_parity_tool MODEL SIZE SCALE OFFSET OUT_DIR IMAGE...\n";
    return 2;
  }
  try {
    torch::NoGradGuard no_grad;
    const int size = std::stoi(argv[2]);
    const float scale = std::stof(argv[3]);
    const float offset = std::stof(argv[4]);

    const std::string spec = argv[1];
    const size_t at = spec.find('@');
    const std::string asset = spec.substr(0, at);
    const std::filesystem::path model_json = p3d::core::asset_path(asset + "_json");
    p3d::core::asset_path(asset + "_bin");
    std::shared_ptr<const p3d::tfjs::GraphModel> graph;
    std::shared_ptr<const p3d::tfjs::LayersModel> layers;
    std::vector<std::string> layer_names;
    if (at == std::string::npos) {
      graph = p3d::tfjs::GraphModel::load(model_json);
    } else {
      layers = p3d::tfjs::LayersModel::load(model_json);
      layer_names = p3d::core::split_comma_list(spec.substr(at + 1));
    }
    for (int arg = 6; arg < argc; ++arg) {
      const std::filesystem::path out_dir =
          std::filesystem::path(argv[5]) / std::to_string(arg - 6);
      std::filesystem::create_directories(out_dir);
      cv::Mat bgr = p3d::core::read_image_file(argv[arg], "test photo");
      cv::Mat rgb, resized;
      cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
      cv::resize(rgb, resized, cv::Size(size, size), 0, 0, cv::INTER_AREA);
      torch::Tensor input = torch::from_blob(resized.data, {1, size, size, 3}, torch::kUInt8)
                                .to(torch::kFloat)
                                .mul(scale)
                                .add(offset);

      std::string input_name = "input";
      std::map<std::string, torch::Tensor> outputs;
      if (graph) {
        input_name = graph->input_names().at(0);
        outputs = graph->run({{input_name, input}});
      } else {
        for (auto& [name, t] : layers->run(input.permute({0, 3, 1, 2}), layer_names)) {
          outputs[name] = t.permute({0, 2, 3, 1});
        }
      }

      nlohmann::json manifest;
      manifest["model"] = model_json.string();
      write_raw(out_dir / "input.f32", input);
      manifest["input"] = entry(input_name, input, "input.f32");
      int k = 0;
      for (const auto& [name, tensor] : outputs) {
        const std::string file = "output" + std::to_string(k++) + ".f32";
        write_raw(out_dir / file, tensor);
        manifest["outputs"].push_back(entry(name, tensor, file));
      }
      std::ofstream(out_dir / "manifest.json") << manifest.dump(2);
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "tfjs_parity_tool: " << e.what() << "\n";
    return 1;
  }
}
