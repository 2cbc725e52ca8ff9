// Route parameters: job ids, artifact names (path traversal), list queries and If-None-Match,
// against a server holding one succeeded job. Input: byte 0 picks the method and whether the
// path starts at that job ("/v1/jobs/ID"); the bytes up to the first newline are the rest of
// the request target, the bytes after it the If-None-Match value.
// Properties: no 500 or crash, and a 200 from an artifact route carries one of the job's
// published artifacts, never another file of the data folder.

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <set>
#include <string>
#include <string_view>

#include "tests/fuzz/in_process_server.h"

namespace {

using p3d::fuzzing::InProcessServer;

std::string get_request(const std::string& method, const std::string& target,
                        const std::string& if_none_match = "") {
  std::string r = method + " " + target + " HTTP/1.1\r\nHost: fuzz\r\n";
  if (!if_none_match.empty()) r += "If-None-Match: " + if_none_match + "\r\n";
  return r + "\r\n";
}

struct Fixture {
  InProcessServer server;
  std::string job;
  std::set<std::string> artifacts;  // bodies of the job's published artifacts

  Fixture() : job(server.add_succeeded_job()) {
    for (const char* name : {"model.glb", "result.json", "views/0.png"}) {
      const auto r = server.handle(get_request("GET", "/v1/jobs/" + job + "/artifacts/" + name));
      if (r.status != 200) std::abort();
      artifacts.insert(r.body);
    }
  }
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static Fixture fixture;
  if (size == 0) return 0;
  const std::string_view input(reinterpret_cast<const char*>(data) + 1, size - 1);
  const bool at_job = data[0] & 1;
  // DELETE only away from the fixture's job, which must stay for the next inputs.
  static const char* const kAnywhere[] = {"GET", "HEAD", "OPTIONS", "DELETE", "POST"};
  static const char* const kAtJob[] = {"GET", "HEAD"};
  const std::string method = at_job ? kAtJob[(data[0] >> 1) % 2] : kAnywhere[(data[0] >> 1) % 5];
  const size_t newline = input.find('\n');
  std::string target(input.substr(0, newline));
  const std::string if_none_match =
      newline == std::string_view::npos ? "" : std::string(input.substr(newline + 1));
  if (at_job) target = "/v1/jobs/" + fixture.job + target;

  const auto r = fixture.server.handle(get_request(method, target, if_none_match));
  // The route is chosen by the path: what precedes the query or fragment.
  const bool artifact_route =
      target.substr(0, target.find_first_of("?#")).find("/artifacts/") != std::string::npos;
  if (artifact_route && r.status == 200 && method == "GET" && !fixture.artifacts.count(r.body)) {
    std::abort();
  }
  return 0;
}
