// Whole HTTP requests, multipart bodies included, through the real routes and handlers
// in-process (in_process_server.h). Property: no input makes the service answer 500 or crash.

#include <cstdint>
#include <string_view>

#include "tests/fuzz/in_process_server.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // Short retention keeps the data folder small while the fuzzer submits jobs for hours.
  static p3d::fuzzing::InProcessServer server(
      [](p3d::server::ServerConfig& c) { c.retention_s = 1; });
  server.handle(std::string_view(reinterpret_cast<const char*>(data), size));
  return 0;
}
