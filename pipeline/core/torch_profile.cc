#include "pipeline/core/torch_profile.h"

#include <torch/csrc/autograd/profiler_legacy.h>

namespace p3d::core {

struct TorchProfile::Recorder {
  explicit Recorder(const std::string& path) : record(path) {}
  torch::autograd::profiler::RecordProfile record;
};

TorchProfile::TorchProfile(const std::filesystem::path& path)
    : recorder_(std::make_unique<Recorder>(path.string())) {}

TorchProfile::~TorchProfile() = default;

}  // namespace p3d::core
