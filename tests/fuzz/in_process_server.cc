#include "tests/fuzz/in_process_server.h"

#include <httplib.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <thread>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "server/http_api.h"
#include "server/job_runner.h"
#include "server/metrics.h"
#include "server/store/sqlite_job_store.h"
#include "tests/server/fake_job.h"
#include "tests/server/server_support.h"

namespace p3d::fuzzing {
namespace {

// One request in, the response out; the peer is always loopback.
class MemoryStream final : public httplib::Stream {
 public:
  explicit MemoryStream(std::string_view in) : in_(in) {}
  bool is_readable() const override { return at_ < in_.size(); }
  bool is_writable() const override { return true; }
  ssize_t read(char* ptr, size_t size) override {
    size = std::min(size, in_.size() - at_);
    std::memcpy(ptr, in_.data() + at_, size);
    at_ += size;
    return ssize_t(size);
  }
  ssize_t write(const char* ptr, size_t size) override {
    out.append(ptr, size);
    return ssize_t(size);
  }
  void get_remote_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 50000;
  }
  void get_local_ip_and_port(std::string& ip, int& port) const override {
    ip = "127.0.0.1";
    port = 8080;
  }
  socket_t socket() const override { return INVALID_SOCKET; }

  std::string out;

 private:
  std::string_view in_;
  size_t at_ = 0;
};

// httplib's request processing is protected; the fuzz harness is the socket loop's stand-in.
class StreamServer final : public httplib::Server {
 public:
  void serve(httplib::Stream& stream) {
    bool closed = false;
    process_request(stream, true, closed, [](httplib::Request&) {});
  }
};

// A finding: says what was wrong and shows the response before libFuzzer saves the input.
[[noreturn]] void finding(const char* what, const std::string& raw) {
  std::fprintf(stderr, "FINDING: %s; the response was:\n%.2000s\n", what, raw.c_str());
  std::abort();
}

RawResponse parse_response(const std::string& raw) {
  RawResponse r;
  if (raw.empty()) return r;
  const size_t end = raw.find("\r\n\r\n");
  if (raw.compare(0, 9, "HTTP/1.1 ") != 0 || end == std::string::npos) {
    finding("not an HTTP/1.1 response", raw);
  }
  r.status = std::atoi(raw.c_str() + 9);
  r.headers = raw.substr(0, end);
  r.body = raw.substr(end + 4);
  return r;
}

}  // namespace

struct InProcessServer::Parts {
  server::ServerConfig config;
  std::unique_ptr<server::JobStore> store;
  server::Metrics metrics;
  std::unique_ptr<server::JobRunner> runner;
  std::unique_ptr<server::ApiContext> context;
  StreamServer http;
};

InProcessServer::InProcessServer(const std::function<void(server::ServerConfig&)>& adjust)
    : parts_(std::make_unique<Parts>()) {
  spdlog::set_level(spdlog::level::off);  // request logs at fuzzing speed are noise
  server::ServerConfig& c = parts_->config;
  c.data_dir =
      std::filesystem::temp_directory_path() /
      ("p3d-fuzz-" + std::to_string(getpid()) + "-" + std::to_string(std::random_device{}()));
  c.workers = 1;
  c.worker_threads = 1;
  c.queue_size = 4;
  if (adjust) adjust(c);
  std::filesystem::create_directories(c.data_dir);
  parts_->store = std::make_unique<server::SqliteJobStore>(c.data_dir);
  server::RunnerOptions options;
  options.workers = c.workers;
  options.worker_threads = c.worker_threads;
  options.queue_size = c.queue_size;
  options.max_attempts = c.max_attempts;
  options.retention_s = c.retention_s;
  parts_->runner = std::make_unique<server::JobRunner>(*parts_->store, testing::fake_job, options,
                                                       parts_->metrics);
  parts_->runner->start();
  parts_->http.set_payload_max_length(size_t(2 * c.max_upload_bytes + (1 << 20)));
  parts_->context.reset(
      new server::ApiContext{c, *parts_->store, *parts_->runner, parts_->metrics, [] {}});
  server::register_routes(parts_->http, *parts_->context);
}

InProcessServer::~InProcessServer() {
  parts_->runner->shutdown(std::chrono::milliseconds(0));
  parts_->runner.reset();
  parts_->store.reset();
  std::error_code ignored;
  std::filesystem::remove_all(parts_->config.data_dir, ignored);
}

RawResponse InProcessServer::handle(std::string_view request) {
  MemoryStream stream(request);
  parts_->http.serve(stream);
  RawResponse response = parse_response(stream.out);
  if (response.status == 500) finding("an internal error", stream.out);
  const bool head = request.substr(0, 4) == "HEAD";  // answered without a body
  if (!head &&
      response.headers.find("Content-Type: application/problem+json") != std::string::npos &&
      nlohmann::json::parse(response.body, nullptr, false).is_discarded()) {
    finding("a problem body that is not JSON", stream.out);
  }
  return response;
}

std::string InProcessServer::add_succeeded_job() {
  const std::string image = testing::test_image();
  const RawResponse posted = handle(multipart_request(
      {{"content", "image/png", image}, {"style", "image/png", image}, {"params", "", "{}"}}));
  if (posted.status != 202) std::abort();
  const std::string id = nlohmann::json::parse(posted.body).at("id");
  for (int i = 0; i < 500; ++i) {
    const RawResponse job = handle("GET /v1/jobs/" + id + " HTTP/1.1\r\nHost: fuzz\r\n\r\n");
    if (nlohmann::json::parse(job.body).at("state") == "succeeded") return id;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::abort();
}

std::string multipart_request(const std::vector<FormPart>& parts) {
  const std::string boundary = "p3dfuzzboundary";
  std::string body;
  for (const FormPart& part : parts) {
    body += "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + part.name + "\"";
    if (!part.content_type.empty()) {
      body += "; filename=\"" + part.name + ".bin\"\r\nContent-Type: " + part.content_type;
    }
    body += "\r\n\r\n" + part.bytes + "\r\n";
  }
  body += "--" + boundary + "--\r\n";
  return "POST /v1/jobs HTTP/1.1\r\nHost: fuzz\r\nContent-Type: multipart/form-data; boundary=" +
         boundary + "\r\nContent-Length: " + std::to_string(body.size()) + "\r\n\r\n" + body;
}

}  // namespace p3d::fuzzing
