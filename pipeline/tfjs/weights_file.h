#pragma once
// Weights-only TensorFlow.js models (a weights manifest JSON beside its shards, the network's
// architecture in the code that uses it, as face-api ships its models).

#include <torch/torch.h>

#include <filesystem>
#include <map>
#include <string>

namespace p3d::tfjs {

// Every weight of the manifest file (a JSON array of {paths, weights} groups), read from the
// shards beside it and dequantised: name -> tensor in TensorFlow's layout (HWIO filters).
// Throws p3d::Error(kAssetMissing) naming a file that cannot be read or parsed.
std::map<std::string, torch::Tensor> read_weights_file(const std::filesystem::path& manifest);

}  // namespace p3d::tfjs
