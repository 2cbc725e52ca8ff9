#pragma once
// TensorFlow conventions that both model runtimes of this folder follow: the graph runtime
// (graph_model.h) and the Keras layers runtime (layers_model.h). Internal to pipeline/tfjs.

#include <torch/torch.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <string>

#include <nlohmann/json.hpp>

namespace p3d::tfjs {

// Throws p3d::Error(kAssetMissing) "tfjs model: what": a model file we cannot use.
[[noreturn]] void fail_model(const std::string& what);

// "DT_FLOAT"/"float32", "DT_INT32"/"int32", "DT_BOOL"/"bool" as a torch type; `where` ends the
// message of the p3d::Error(kInvalidArgument) thrown for another type.
torch::ScalarType dtype_of(const std::string& tf_type, const std::string& where);

// TF 'SAME' padding of one spatial axis (input size, kernel, stride, dilation): output =
// ceil(in / stride); the total padding is split with the extra row or column at the end
// (bottom/right), unlike torch's symmetric padding.
void same_pad(int64_t in, int64_t k, int64_t s, int64_t d, int64_t& before, int64_t& after);

// A model.json parsed. Throws p3d::Error(kAssetMissing) naming the file when it cannot be read
// or is not JSON.
nlohmann::json read_model_json(const std::filesystem::path& model_json);

// Every weight of a tfjs weightsManifest, read from the shard files under `dir`: name ->
// tensor (float32, int32 or bool), dequantised (float16, uint8 and uint16 affine) as tfjs does.
std::map<std::string, torch::Tensor> read_weights(const nlohmann::json& manifest,
                                                  const std::filesystem::path& dir);

}  // namespace p3d::tfjs
