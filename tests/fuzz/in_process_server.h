#pragma once
// The service's real routes and handlers (server/http_api.cc) behind an in-memory connection:
// a fuzz input is the raw bytes of one HTTP request, and the raw response comes back from
// memory, with no socket. Jobs run tests/server/fake_job.h in a real JobRunner and SQLite store.

#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <string_view>

#include "server/config.h"

namespace p3d::fuzzing {

struct RawResponse {
  int status = 0;  // 0 when nothing was written
  std::string headers, body;
};

class InProcessServer {
 public:
  // A fresh data folder under the temp dir; `adjust` may change the test config.
  explicit InProcessServer(const std::function<void(server::ServerConfig&)>& adjust = {});
  ~InProcessServer();  // stops the workers and removes the data folder

  // Handles one request. Aborts (a fuzz finding) when the service answers 500 or its problem
  // body is not JSON: client bytes must never cause an internal error.
  RawResponse handle(std::string_view request);

  // Submits one job of the fake pipeline and waits until it has succeeded; returns its id.
  std::string add_succeeded_job();

 private:
  struct Parts;
  std::unique_ptr<Parts> parts_;
};

// A raw multipart/form-data POST /v1/jobs with these parts (name, content type, bytes).
struct FormPart {
  std::string name, content_type, bytes;
};
std::string multipart_request(const std::vector<FormPart>& parts);

}  // namespace p3d::fuzzing
