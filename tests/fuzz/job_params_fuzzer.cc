// The "params" part of a job, landmark lists and face boxes included (proto/job.cc).
// Properties: any JSON is either accepted or refused with kInvalidArgument naming a field (no
// other exception), and accepted params are a fixed point of parse -> serialise -> parse.

#include <cstdint>
#include <cstdlib>
#include <string_view>

#include <nlohmann/json.hpp>

#include "proto/error.h"
#include "proto/job.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using nlohmann::json;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const json input = json::parse(text, nullptr, false);
  if (input.is_discarded()) return 0;
  json normal;
  try {
    normal = p3d::job_params_to_json(p3d::parse_job_params(input));
  } catch (const p3d::Error& e) {
    const std::string_view message = e.what();
    if (e.code() != p3d::ErrorCode::kInvalidArgument || message.find(": ") == 0 ||
        message.find(": ") == std::string_view::npos) {
      std::abort();
    }
    return 0;
  }
  if (p3d::job_params_to_json(p3d::parse_job_params(normal)) != normal) std::abort();
  return 0;
}
