#pragma once
// libtorch's operator profiler behind a torch-free interface, for finding where a job's time
// goes (`portrait3d stylize --profile FILE`; deploy/profile_summary.mjs totals the trace).

#include <filesystem>
#include <memory>

namespace p3d::core {

// Records every torch operator the process runs while it lives and writes them to `path` as a
// Chrome trace (chrome://tracing, Perfetto) when destroyed. Profiling adds a few microseconds
// an operator.
class TorchProfile {
 public:
  explicit TorchProfile(const std::filesystem::path& path);
  ~TorchProfile();
  TorchProfile(const TorchProfile&) = delete;
  TorchProfile& operator=(const TorchProfile&) = delete;

 private:
  struct Recorder;
  std::unique_ptr<Recorder> recorder_;
};

}  // namespace p3d::core
