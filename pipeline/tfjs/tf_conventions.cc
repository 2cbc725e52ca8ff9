#include "pipeline/tfjs/tf_conventions.h"
#include "pipeline/tfjs/weights_file.h"

#include <algorithm>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include "proto/error.h"

namespace p3d::tfjs {

using Json = nlohmann::json;

[[noreturn]] void fail_model(const std::string& what) {
  throw Error(ErrorCode::kAssetMissing, "tfjs model: " + what);
}

torch::ScalarType dtype_of(const std::string& tf_type, const std::string& where) {
  if (tf_type == "DT_FLOAT" || tf_type == "float32") return torch::kFloat;
  if (tf_type == "DT_INT32" || tf_type == "int32") return torch::kInt;
  if (tf_type == "DT_BOOL" || tf_type == "bool") return torch::kBool;
  throw Error(ErrorCode::kInvalidArgument,
              "tfjs model: unsupported dtype '" + tf_type + "' " + where);
}

void same_pad(int64_t in, int64_t k, int64_t s, int64_t d, int64_t& before, int64_t& after) {
  int64_t out = (in + s - 1) / s;
  int64_t total = std::max<int64_t>((out - 1) * s + (k - 1) * d + 1 - in, 0);
  before = total / 2;
  after = total - before;
}

nlohmann::json read_model_json(const std::filesystem::path& model_json) {
  std::ifstream in(model_json);
  if (!in) fail_model("cannot read " + model_json.string() + " (run deploy/install_assets.sh)");
  try {
    return Json::parse(in);
  } catch (const Json::exception& e) {
    fail_model(model_json.string() + " is not valid JSON: " + e.what());
  }
}

namespace {

// A weight's element count from its manifest shape.
int64_t element_count(const std::vector<int64_t>& shape) {
  int64_t n = 1;
  for (int64_t s : shape) n *= s;
  return n;
}

}  // namespace

std::map<std::string, torch::Tensor> read_weights(const Json& manifest,
                                                  const std::filesystem::path& dir) {
  std::map<std::string, torch::Tensor> weights;
  if (!manifest.is_array()) return weights;
  for (const Json& group : manifest) {
    std::string data;
    for (const Json& p : group.at("paths")) {
      const std::filesystem::path file = dir / p.get<std::string>();
      std::ifstream in(file, std::ios::binary);
      if (!in) {
        throw Error(ErrorCode::kAssetMissing, "tfjs model: cannot read weight file " +
                                                  file.string() +
                                                  " (run deploy/install_assets.sh)");
      }
      std::ostringstream buf;
      buf << in.rdbuf();
      data += buf.str();
    }
    size_t offset = 0;
    for (const Json& w : group.at("weights")) {
      const std::string name = w.at("name").get<std::string>();
      const std::vector<int64_t> shape = w.at("shape").get<std::vector<int64_t>>();
      const int64_t n = element_count(shape);
      const std::string dtype = w.at("dtype").get<std::string>();
      const torch::ScalarType type = dtype_of(dtype, "of weight '" + name + "'");
      std::string qtype;
      if (w.contains("quantization")) qtype = w["quantization"].at("dtype").get<std::string>();
      size_t elem = type == torch::kBool ? 1 : 4;
      if (qtype == "float16" || qtype == "uint16") elem = 2;
      if (qtype == "uint8") elem = 1;
      if (!qtype.empty() && qtype != "float16" && qtype != "uint16" && qtype != "uint8") {
        fail_model("unsupported quantization '" + qtype + "' of weight '" + name + "'");
      }
      const size_t bytes = static_cast<size_t>(n) * elem;
      if (offset + bytes > data.size()) {
        throw Error(ErrorCode::kAssetMissing, "tfjs model: weight data of '" + name +
                                                  "' runs past the end of the weight files in " +
                                                  dir.string() + " (truncated?)");
      }
      torch::Tensor t;
      if (qtype == "float16") {
        t = torch::empty({n}, torch::kHalf);
        std::memcpy(t.data_ptr(), data.data() + offset, bytes);
        t = t.to(torch::kFloat);
      } else if (!qtype.empty()) {
        // Affine quantisation: value = q * scale + min.
        t = torch::empty({n}, qtype == "uint8" ? torch::kByte : torch::kInt);
        if (qtype == "uint8") {
          std::memcpy(t.data_ptr(), data.data() + offset, bytes);
        } else {
          auto* dst = t.data_ptr<int32_t>();
          for (int64_t i = 0; i < n; ++i) {
            uint16_t v;
            std::memcpy(&v, data.data() + offset + 2 * i, 2);
            dst[i] = v;
          }
        }
        const Json& q = w["quantization"];
        t = t.to(torch::kFloat) * q.at("scale").get<double>() + q.at("min").get<double>();
        if (type == torch::kInt) t = t.round().to(torch::kInt);
      } else {
        t = torch::empty({n}, type);
        std::memcpy(t.data_ptr(), data.data() + offset, bytes);
      }
      offset += bytes;
      weights[name] = t.reshape(shape);
    }
  }
  return weights;
}

std::map<std::string, torch::Tensor> read_weights_file(const std::filesystem::path& manifest) {
  return read_weights(read_model_json(manifest), manifest.parent_path());
}

}  // namespace p3d::tfjs
