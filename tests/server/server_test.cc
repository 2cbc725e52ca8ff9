// The HTTP service over real loopback HTTP, with the fake job function standing in for the
// pipeline (tests/server/fake_job.h). The real pipeline runs in server_e2e_test.cc.

#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cstdio>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <thread>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/sinks/stdout_sinks.h>

#include "server/config.h"
#include "server/json_log.h"
#include "server/server.h"
#include "tests/server/fake_job.h"
#include "tests/server/server_support.h"

namespace p3d::server {
namespace {

using nlohmann::json;
using p3d::testing::body_of;
using p3d::testing::job_form;
using p3d::testing::test_image;
using p3d::testing::wait_finished;
using p3d::testing::wait_state;
namespace fs = std::filesystem;

class ServerTest : public ::testing::Test {
 protected:
  void start(
      const std::function<void(ServerConfig&)>& adjust = {}, JobFn fn = testing::fake_job,
      std::function<void()> ready = [] {}) {
    ServerConfig c;
    c.port = 0;
    c.data_dir = dir_.path();
    c.workers = 1;
    c.worker_threads = 1;
    c.queue_size = 8;
    c.max_upload_bytes = 1 << 20;
    c.video.max_bytes = 1 << 20;  // a body may hold 4 MiB: two images, a video and 1 MiB
    c.shutdown_grace_s = 2;
    if (adjust) adjust(c);
    server_ = std::make_unique<Server>(c, std::move(fn), std::move(ready));
    server_->start();
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_read_timeout(10);
  }

  std::string submit(const std::string& params = "", const httplib::Headers& headers = {}) {
    auto res = client_->Post("/v1/jobs", headers, job_form(params));
    EXPECT_TRUE(res);
    if (!res) return "";
    EXPECT_EQ(res->status, 202) << res->body;
    return body_of(res).value("id", "");
  }

  testing::TempDir dir_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<httplib::Client> client_;
};

void expect_problem(const httplib::Result& res, int status, const std::string& code,
                    const std::string& field = "") {
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, status) << res->body;
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/problem+json");
  const json body = body_of(res);
  EXPECT_EQ(body.value("code", ""), code) << res->body;
  EXPECT_EQ(body.value("status", 0), status);
  if (!field.empty()) {
    EXPECT_EQ(body.value("field", ""), field) << res->body;
  }
}

TEST(ServerConfigTest, FlagsWinOverEnvironmentAndErrorsNameTheSetting) {
  setenv("PORTRAIT3D_QUEUE_SIZE", "7", 1);
  setenv("PORTRAIT3D_PORT", "9001", 1);
  const ServerConfig c = load_config([](const std::string& flag) -> std::optional<std::string> {
    if (flag == "port") return "9002";
    if (flag == "retention") return "2h";
    if (flag == "cors-origins") return "http://a.example, http://b.example";
    return std::nullopt;
  });
  EXPECT_EQ(c.queue_size, 7);
  EXPECT_EQ(c.port, 9002);
  EXPECT_DOUBLE_EQ(c.retention_s, 7200);
  EXPECT_EQ(c.cors_origins, (std::vector<std::string>{"http://a.example", "http://b.example"}));
  setenv("PORTRAIT3D_QUEUE_SIZE", "lots", 1);
  try {
    load_config([](const std::string&) { return std::nullopt; });
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("PORTRAIT3D_QUEUE_SIZE"), std::string::npos) << e.what();
  }
  unsetenv("PORTRAIT3D_QUEUE_SIZE");
  unsetenv("PORTRAIT3D_PORT");
  EXPECT_DOUBLE_EQ(parse_duration("15m", "x"), 900);
  EXPECT_THROW(parse_duration("5w", "x"), Error);
  testing::TempDir dir;
  testing::write_text(dir.path() / "keys", "# service keys\nkey-a\n\n  key-b  \n");
  const ServerConfig keyed =
      load_config([&](const std::string& flag) -> std::optional<std::string> {
        if (flag == "api-keys-file") return (dir.path() / "keys").string();
        return std::nullopt;
      });
  EXPECT_EQ(keyed.api_keys, (std::vector<std::string>{"key-a", "key-b"}));
  EXPECT_THROW(load_config([&](const std::string& flag) -> std::optional<std::string> {
                 if (flag == "api-keys-file") return (dir.path() / "missing").string();
                 return std::nullopt;
               }),
               Error);
  ServerConfig sized;
  sized.size_for_machine(2);
  EXPECT_EQ(sized.workers, 1);
  EXPECT_EQ(sized.worker_threads, 2);
}

TEST(JsonLogTest, StderrLineLibrary) {
  EXPECT_EQ(stderr_line_library("libpng warning: iCCP: known incorrect sRGB profile"), "libpng");
  EXPECT_EQ(stderr_line_library("libdc1394 error: Failed to initialize libdc1394"), "libdc1394");
  EXPECT_EQ(stderr_line_library("OpenCV warning: x"), "OpenCV");
  EXPECT_EQ(stderr_line_library("libgomp: Invalid value"), "libgomp");
  EXPECT_EQ(stderr_line_library("Warning: something"), "");
  EXPECT_EQ(stderr_line_library("[W NNPACK.cpp:80] Could not initialize NNPACK"), "");
  EXPECT_EQ(stderr_line_library("iCCP: too short"), "");
}

// Text written straight to fd 2 becomes JSON lines of the log, which itself still reaches the
// original stderr (here a file); after the scope fd 2 is that file again.
TEST(JsonLogTest, StderrTextBecomesJsonLines) {
  testing::TempDir dir;
  const std::filesystem::path file = dir.path() / "stderr";
  std::fflush(stderr);
  const int original = dup(STDERR_FILENO);
  const int fd = open(file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  ASSERT_GE(fd, 0);
  dup2(fd, STDERR_FILENO);
  close(fd);
  auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>(
      "stderr-test", std::make_shared<spdlog::sinks::stderr_sink_mt>()));
  {
    StderrToLog capture;
    spdlog::info("logged");
    std::fprintf(stderr, "libpng warning: iCCP: too short\n\n");
    std::fputs("  \nno newline at the end", stderr);
  }
  std::fputs("after\n", stderr);
  std::fflush(stderr);
  spdlog::set_default_logger(previous);
  dup2(original, STDERR_FILENO);
  close(original);

  std::ifstream in(file);
  std::string line;
  std::map<std::string, json> by_msg;
  std::vector<std::string> raw;
  while (std::getline(in, line)) {
    const json j = json::parse(line, nullptr, false);
    if (j.is_object()) {
      by_msg[j.value("msg", "")] = j;
    } else {
      raw.push_back(line);
    }
  }
  EXPECT_EQ(raw, std::vector<std::string>{"after"});
  ASSERT_EQ(by_msg.size(), 3u);
  EXPECT_EQ(by_msg["logged"]["level"], "info");
  EXPECT_FALSE(by_msg["logged"].contains("stream"));
  const json& png = by_msg["libpng warning: iCCP: too short"];
  EXPECT_EQ(png["level"], "warning");
  EXPECT_EQ(png["library"], "libpng");
  EXPECT_EQ(png["stream"], "stderr");
  EXPECT_EQ(by_msg["no newline at the end"]["stream"], "stderr");
  EXPECT_FALSE(by_msg["no newline at the end"].contains("library"));
}

TEST(JsonLogTest, LinesAreJsonObjectsWithTheJobId) {
  std::ostringstream out;
  auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>(
      "test", std::make_shared<spdlog::sinks::ostream_sink_mt>(out)));
  use_json_logs();
  {
    LogJobScope scope("0123abcd");
    spdlog::info("stage \"texture\"");
  }
  log_fields(spdlog::level::warn, "http request", {{"status", 404}});
  spdlog::set_default_logger(previous);
  std::istringstream lines(out.str());
  std::string line;
  std::getline(lines, line);
  const json first = json::parse(line);
  EXPECT_EQ(first["msg"], "stage \"texture\"");
  EXPECT_EQ(first["job_id"], "0123abcd");
  EXPECT_EQ(first["level"], "info");
  std::getline(lines, line);
  const json second = json::parse(line);
  EXPECT_EQ(second["status"], 404);
  EXPECT_FALSE(second.contains("job_id"));
}

TEST_F(ServerTest, JobRunsAndServesItsArtifactsWithETags) {
  start();
  auto res = client_->Post("/v1/jobs", job_form(R"({"seed": 5, "preset": "fast"})"));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const json accepted = body_of(res);
  const std::string id = accepted["id"];
  EXPECT_EQ(res->get_header_value("Location"), "/v1/jobs/" + id);
  EXPECT_EQ(accepted["params"]["seed"], 5);

  const json job = wait_finished(*client_, id);
  ASSERT_EQ(job["state"], "succeeded") << job.dump();
  EXPECT_EQ(job["progress"], 1.0);
  EXPECT_EQ(job["attempts"], 1);
  EXPECT_TRUE(job["stage_seconds"].contains("texture"));
  std::set<std::string> names;
  for (const json& a : job["artifacts"]) names.insert(a["name"].get<std::string>());
  EXPECT_EQ(names, (std::set<std::string>{"model.glb", "result.json", "views/0.png", "rig.json",
                                          "texture.png"}));

  auto glb = client_->Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str());
  ASSERT_TRUE(glb);
  EXPECT_EQ(glb->status, 200);
  EXPECT_EQ(glb->get_header_value("Content-Type"), "model/gltf-binary");
  EXPECT_EQ(glb->body, "glTF fake model of content.png");
  const std::string etag = glb->get_header_value("ETag");
  ASSERT_FALSE(etag.empty());
  auto again =
      client_->Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str(), {{"If-None-Match", etag}});
  ASSERT_TRUE(again);
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());
  auto other = client_->Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str(),
                            {{"If-None-Match", "\"something-else\""}});
  EXPECT_EQ(other->status, 200);
  auto view = client_->Get(("/v1/jobs/" + id + "/artifacts/views/0.png").c_str());
  EXPECT_EQ(view->status, 200);
  EXPECT_EQ(view->get_header_value("Content-Type"), "image/png");

  // Only names from the job's table are served: no unlisted file, no path tricks.
  for (const std::string name : {"secret.txt", "../input/content.png", "views/../../../jobs.db",
                                 "%2e%2e/input/content.png", "views/1.png"}) {
    expect_problem(client_->Get(("/v1/jobs/" + id + "/artifacts/" + name).c_str()), 404,
                   "not_found");
  }
}

TEST_F(ServerTest, FailedJobReportsItsErrorCode) {
  start();
  const std::string id = submit(R"({"seed": 13})");
  const json job = wait_finished(*client_, id);
  EXPECT_EQ(job["state"], "failed");
  EXPECT_EQ(job["error"]["code"], "no_face");
  EXPECT_TRUE(job["artifacts"].empty());
}

TEST_F(ServerTest, EventsStreamProgressUntilTheJobEnds) {
  start();
  const std::string id = submit(R"({"iterations": 10})");
  std::string stream;
  auto res = client_->Get(("/v1/jobs/" + id + "/events").c_str(), [&](const char* data, size_t n) {
    stream.append(data, n);
    return stream.size() < (1 << 20);
  });
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/event-stream");
  std::vector<json> events;
  size_t at = 0;
  while ((at = stream.find("data: ", at)) != std::string::npos) {
    const size_t end = stream.find('\n', at);
    events.push_back(json::parse(stream.substr(at + 6, end - at - 6)));
    at = end;
  }
  ASSERT_GE(events.size(), 3u) << stream;
  EXPECT_EQ(events.back()["state"], "succeeded");
  double last = -1;
  for (const json& e : events) {
    EXPECT_GE(e["progress"].get<double>(), last);
    last = e["progress"];
  }
  EXPECT_NE(stream.find("event: progress"), std::string::npos);
}

// Every event has an id, growing; a client reconnecting with Last-Event-ID gets only newer ones
// (nothing at all once it has seen the end).
TEST_F(ServerTest, EventIdsGrowAndLastEventIdResumesAfterThem) {
  start();
  const std::string id = submit(R"({"iterations": 10})");
  const std::string path = "/v1/jobs/" + id + "/events";
  auto read_ids = [&](const httplib::Headers& headers) {
    std::string stream;
    auto res = client_->Get(path.c_str(), headers, [&](const char* data, size_t n) {
      stream.append(data, n);
      return stream.size() < (1 << 20);
    });
    EXPECT_TRUE(res && res->status == 200);
    std::vector<int64_t> ids;
    for (size_t at = 0; (at = stream.find("\nid: ", at)) != std::string::npos; ++at) {
      ids.push_back(std::stoll(stream.substr(at + 5)));
    }
    return ids;
  };
  const std::vector<int64_t> all = read_ids({});
  ASSERT_GE(all.size(), 3u);
  for (size_t i = 1; i < all.size(); ++i) EXPECT_GT(all[i], all[i - 1]);
  EXPECT_TRUE(read_ids({{"Last-Event-ID", std::to_string(all.back())}}).empty());
  const std::vector<int64_t> older = read_ids({{"Last-Event-ID", std::to_string(all.front())}});
  ASSERT_EQ(older.size(), 1u);  // the job has ended: its final snapshot, once
  EXPECT_EQ(older[0], all.back());
}

// Found by the soak test: streams on a queued job whose clients had gone held their slots until
// a 15 s keep-alive; every slot was taken and new clients got 503 meanwhile.
TEST_F(ServerTest, EventStreamSlotsOfClientsThatLeftComeFreeWithinSeconds) {
  start([](ServerConfig& c) { c.max_event_streams = 2; });
  const std::string busy = submit(R"({"iterations": 5000})");  // holds the only worker
  const std::string queued = submit();
  ASSERT_TRUE(wait_state(*client_, busy, "running"));
  const std::string path = "/v1/jobs/" + queued + "/events";
  // Opens a stream, reads its first bytes and hangs up; true when it was a stream, not a 503.
  const auto open_and_leave = [&] {
    httplib::Client c("127.0.0.1", server_->port());
    std::string first;
    c.Get(path.c_str(), [&](const char* data, size_t n) {
      first.append(data, n);
      return false;
    });
    return first.rfind("event: state", 0) == 0;
  };
  ASSERT_TRUE(open_and_leave());
  ASSERT_TRUE(open_and_leave());
  const auto left = std::chrono::steady_clock::now();
  bool reopened = false;
  while (!reopened && std::chrono::steady_clock::now() - left < std::chrono::seconds(6)) {
    reopened = open_and_leave();
    if (!reopened) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  EXPECT_TRUE(reopened) << "no stream slot came free within 6 s";
  client_->Delete(("/v1/jobs/" + busy).c_str());
  client_->Delete(("/v1/jobs/" + queued).c_str());
}

TEST_F(ServerTest, TwentyConcurrentSubmissionsAreAcceptedOrTold429AndAllAcceptedFinish) {
  start([](ServerConfig& c) { c.queue_size = 5; });
  std::vector<std::thread> threads;
  std::mutex mutex;
  std::vector<std::string> accepted;
  std::vector<int> statuses;
  std::vector<std::string> retry_after;
  for (int i = 0; i < 20; ++i) {
    threads.emplace_back([&, i] {
      httplib::Client client("127.0.0.1", server_->port());
      client.set_read_timeout(20);
      auto res = client.Post("/v1/jobs", job_form("{\"seed\": " + std::to_string(100 + i) + "}"));
      std::lock_guard<std::mutex> lock(mutex);
      statuses.push_back(res ? res->status : -int(res.error()));
      if (res && res->status == 202) accepted.push_back(body_of(res)["id"]);
      if (res && res->status == 429) retry_after.push_back(res->get_header_value("Retry-After"));
    });
  }
  for (auto& t : threads) t.join();
  for (int s : statuses) EXPECT_TRUE(s == 202 || s == 429) << s;
  EXPECT_GE(accepted.size(), 5u);
  EXPECT_EQ(accepted.size() + retry_after.size(), 20u);
  for (const std::string& r : retry_after) EXPECT_GE(std::stoi(r), 1);
  for (const std::string& id : accepted) {
    EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded") << id;
  }
}

TEST_F(ServerTest, EveryBadInputGetsItsDocumentedStatus) {
  start();
  const std::string png = test_image();
  expect_problem(client_->Post("/v1/jobs", "{}", "application/json"), 415,
                 "unsupported_media_type");
  expect_problem(client_->Post("/v1/jobs", httplib::MultipartFormDataItems{{"style", png, "s.png",
                                                                            "image/png"}}),
                 422, "invalid_argument", "content");
  expect_problem(client_->Post("/v1/jobs", job_form("", "this is not an image", png)), 422,
                 "invalid_image", "content");
  // A PNG whose header claims 60000 x 60000 pixels: refused before any decoding.
  std::string bomb = png;
  const unsigned char big[8] = {0, 0, 0xEA, 0x60, 0, 0, 0xEA, 0x60};
  bomb.replace(16, 8, reinterpret_cast<const char*>(big), 8);
  expect_problem(client_->Post("/v1/jobs", job_form("", png, bomb)), 413, "image_too_large",
                 "style");
  expect_problem(client_->Post("/v1/jobs", job_form("", test_image(16, 16), png)), 422,
                 "invalid_image", "content");
  expect_problem(client_->Post("/v1/jobs", job_form("", std::string(1 << 20, 'x') + png, png)), 413,
                 "payload_too_large", "content");
  expect_problem(client_->Post("/v1/jobs", job_form("", std::string(5 << 20, 'x'), png)), 413,
                 "payload_too_large");
  expect_problem(client_->Post("/v1/jobs", job_form("{not json")), 422, "invalid_argument",
                 "params");
  expect_problem(client_->Post("/v1/jobs", job_form(R"({"style_weight": 99})")), 422,
                 "invalid_argument", "style_weight");
  expect_problem(client_->Post("/v1/jobs", job_form(R"({"colour": 1})")), 422, "invalid_argument",
                 "colour");
  auto form = job_form();
  form.push_back({"extra", "1", "", ""});
  expect_problem(client_->Post("/v1/jobs", form), 422, "invalid_argument", "extra");
  auto twice = job_form();
  twice.push_back(twice.front());
  expect_problem(client_->Post("/v1/jobs", twice), 422, "invalid_argument", "content");
  expect_problem(
      client_->Post("/v1/jobs", {{"Idempotency-Key", std::string(300, 'k')}}, job_form()), 422,
      "invalid_argument", "Idempotency-Key");
  expect_problem(client_->Get("/v1/jobs?limit=0"), 422, "invalid_argument", "limit");
  expect_problem(client_->Get("/v1/jobs?state=done"), 422, "invalid_argument", "state");
  expect_problem(client_->Get("/v1/jobs?cursor=abc"), 422, "invalid_argument", "cursor");
  expect_problem(client_->Get("/v1/jobs/0123456789abcdef0123456789abcdef"), 404, "not_found");
  expect_problem(client_->Get("/v1/jobs/not-an-id"), 404, "not_found");
  expect_problem(client_->Delete("/v1/jobs/0123456789abcdef0123456789abcdef"), 404, "not_found");
  expect_problem(client_->Get("/nowhere"), 404, "not_found");
  // Nothing was accepted along the way.
  EXPECT_TRUE(body_of(client_->Get("/v1/jobs"))["jobs"].empty());
}

// Found by the soak test: requests httplib refuses itself (a malformed multipart body) were
// answered HTTP 400 with a problem saying 422.
TEST_F(ServerTest, RequestsHttplibRefusesGetAProblemWithTheSameStatus) {
  start();
  expect_problem(
      client_->Post("/v1/jobs", "--nope\r\nnot a part", "multipart/form-data; boundary=nope"), 400,
      "bad_request");
  expect_problem(client_->Put("/v1/jobs", "{}", "application/json"), 404, "not_found");
  EXPECT_TRUE(body_of(client_->Get("/v1/jobs"))["jobs"].empty());
}

// Found on a fresh Debian 12, whose Node.js 18 fetch writes a form in pieces: httplib's own
// multipart parser lost the form when the first piece of the body ended before the first
// boundary line, and the upload was refused with 400. Here the body goes out a few bytes at a
// time, then chunked, and the job's inputs must be the bytes sent.
TEST_F(ServerTest, AFormWrittenInSmallPiecesIsReadWhole) {
  start();
  const std::string content = test_image(48, 40), style = test_image(40, 48, ".jpg");
  const std::string boundary = "----piecewise-form-0123";
  auto part = [&](const std::string& name, const std::string& type, const std::string& bytes) {
    return "--" + boundary + "\r\nContent-Disposition: form-data; name=\"" + name +
           "\"; filename=\"" + name + "\"\r\nContent-Type: " + type + "\r\n\r\n" + bytes + "\r\n";
  };
  const std::string body =
      part("content", "image/png", content) + part("style", "image/jpeg", style) +
      part("params", "application/json", R"({"seed": 5})") + "--" + boundary + "--\r\n";

  for (const bool chunked : {false, true}) {
    SCOPED_TRACE(chunked ? "chunked" : "Content-Length");
    const int fd = socket(AF_INET, SOCK_STREAM, 0);
    ASSERT_GE(fd, 0);
    const int one = 1;
    setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    sockaddr_in address{};
    address.sin_family = AF_INET;
    address.sin_port = htons(uint16_t(server_->port()));
    address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ASSERT_EQ(connect(fd, reinterpret_cast<sockaddr*>(&address), sizeof address), 0);
    auto send_all = [fd](const std::string& bytes) {
      ASSERT_EQ(send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL), ssize_t(bytes.size()));
      std::this_thread::sleep_for(std::chrono::milliseconds(2));  // each piece its own read
    };
    send_all(
        "POST /v1/jobs HTTP/1.1\r\nHost: test\r\nConnection: close\r\n"
        "Content-Type: multipart/form-data; boundary=\"" +
        boundary + "\"\r\n" +
        (chunked ? std::string("Transfer-Encoding: chunked\r\n")
                 : "Content-Length: " + std::to_string(body.size()) + "\r\n") +
        "\r\n");
    for (size_t at = 0; at < body.size();) {
      const size_t n = std::min(body.size() - at, at < 300 ? size_t(7) : size_t(4096));
      std::ostringstream chunk;
      if (chunked) chunk << std::hex << n << "\r\n";
      chunk << body.substr(at, n) << (chunked ? "\r\n" : "");
      send_all(chunk.str());
      at += n;
    }
    if (chunked) send_all("0\r\n\r\n");
    std::string response;
    char buffer[4096];
    for (ssize_t n; (n = recv(fd, buffer, sizeof buffer, 0)) > 0;) response.append(buffer, n);
    close(fd);
    ASSERT_EQ(response.compare(0, 12, "HTTP/1.1 202"), 0) << response;
    const json job = json::parse(response.substr(response.find("\r\n\r\n") + 4));
    const std::string id = job.value("id", "");
    EXPECT_EQ(job["params"]["seed"], 5);
    EXPECT_EQ(testing::read_text(dir_.path() / "jobs" / id / "input" / "content.png"), content);
    EXPECT_EQ(testing::read_text(dir_.path() / "jobs" / id / "input" / "style.jpg"), style);
    EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  }
}

// Found by the soak test: a download racing a DELETE (or the janitor) answered 422 with the
// data folder's absolute path in the detail. The file is gone: 404, and no path.
TEST_F(ServerTest, ArtifactWhoseFileWentAwayIsNotFoundAndShowsNoPath) {
  start();
  const std::string id = submit();
  ASSERT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  fs::remove(dir_.path() / "jobs" / id / "output" / "model.glb");
  const auto res = client_->Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str());
  expect_problem(res, 404, "not_found");
  EXPECT_EQ(res->body.find(dir_.path().string()), std::string::npos) << res->body;
}

// Found by fuzz_http_request: a Range header cut problem bodies (a 404 answered with the first
// 11 bytes of its JSON). Problems are whole; artifacts still come in parts.
TEST_F(ServerTest, RangeAppliesToArtifactsButNeverCutsAProblem) {
  start();
  const httplib::Headers range = {{"Range", "bytes=0-10"}};
  expect_problem(client_->Get("/nowhere", range), 404, "not_found");
  expect_problem(client_->Get("/v1/jobs?limit=0", range), 422, "invalid_argument", "limit");
  const std::string id = submit();
  ASSERT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  const std::string artifacts = "/v1/jobs/" + id + "/artifacts/";
  expect_problem(client_->Get((artifacts + "nothing.bin").c_str(), range), 404, "not_found");
  auto part = client_->Get((artifacts + "model.glb").c_str(), range);
  ASSERT_TRUE(part);
  EXPECT_EQ(part->status, 206);
  EXPECT_EQ(part->body, "glTF fake m") << part->get_header_value("Content-Range");
}

// Found by fuzz_routes: a problem quoting bytes that are not UTF-8 threw while being written and
// ended the process. They are now replaced (U+FFFD) and the server goes on.
TEST_F(ServerTest, ClientBytesThatAreNotUtf8AreQuotedAndTheServerGoesOn) {
  start();
  expect_problem(client_->Get("/%F8%09%09%F8"), 404, "not_found");
  auto form = job_form();
  form.push_back({"bad\xF8name", "1", "", ""});
  expect_problem(client_->Post("/v1/jobs", form), 422, "invalid_argument");
  const auto res = client_->Get("/%FF");
  ASSERT_TRUE(res);
  EXPECT_NE(body_of(res)["detail"].get<std::string>().find("\xEF\xBF\xBD"), std::string::npos)
      << res->body;
  EXPECT_EQ(client_->Get("/healthz")->status, 200);
}

TEST_F(ServerTest, IdempotencyKeyReturnsTheSameJob) {
  start();
  auto first = client_->Post("/v1/jobs", {{"Idempotency-Key", "abc-1"}}, job_form());
  auto second = client_->Post("/v1/jobs", {{"Idempotency-Key", "abc-1"}}, job_form());
  auto third = client_->Post("/v1/jobs", {{"Idempotency-Key", "abc-2"}}, job_form());
  ASSERT_TRUE(first && second && third);
  EXPECT_EQ(body_of(first)["id"], body_of(second)["id"]);
  EXPECT_NE(body_of(first)["id"], body_of(third)["id"]);
  EXPECT_EQ(second->get_header_value("Idempotent-Replayed"), "true");
  EXPECT_EQ(body_of(client_->Get("/v1/jobs"))["jobs"].size(), 2u);
}

TEST_F(ServerTest, DeleteCancelsQueuedAndRunningJobsAndRemovesTheirFiles) {
  start();
  const std::string running = submit(R"({"iterations": 1000})");  // 20 s unless canceled
  const std::string queued = submit();
  ASSERT_TRUE(wait_state(*client_, running, "running"));
  auto q = client_->Delete(("/v1/jobs/" + queued).c_str());
  ASSERT_TRUE(q);
  EXPECT_EQ(q->status, 200);
  EXPECT_EQ(body_of(q)["state"], "canceled");
  EXPECT_FALSE(fs::exists(dir_.path() / "jobs" / queued));

  auto r = client_->Delete(("/v1/jobs/" + running).c_str());
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 202);
  const json asked = body_of(r);  // still running and flagged, or already stopped
  EXPECT_TRUE(asked["cancel_requested"] == true || asked["state"] == "canceled") << r->body;
  EXPECT_EQ(wait_finished(*client_, running, 250)["state"], "canceled");
  EXPECT_FALSE(fs::exists(dir_.path() / "jobs" / running));

  // A finished job is deleted outright.
  auto d = client_->Delete(("/v1/jobs/" + running).c_str());
  EXPECT_EQ(d->status, 204);
  expect_problem(client_->Get(("/v1/jobs/" + running).c_str()), 404, "not_found");
}

// A job that stops the instant it sees the flag often ends before the DELETE handler replies;
// the status still says what the request did (CI once saw 200 here when it read the state).
TEST_F(ServerTest, CancelOfARunningJobIs202EvenWhenTheJobEndsBeforeTheReply) {
  const JobFn stops_at_once = [](const JobInput&, const ProgressFn& progress,
                                 const std::atomic<bool>& cancel) -> JobOutcome {
    JobProgress p;
    p.stage = "texture";
    progress(p);
    while (!cancel) std::this_thread::yield();
    throw Error(ErrorCode::kCanceled, "canceled");
  };
  start({}, stops_at_once);
  for (int i = 0; i < 20; ++i) {
    const std::string id = submit();
    ASSERT_TRUE(wait_state(*client_, id, "running"));
    auto r = client_->Delete(("/v1/jobs/" + id).c_str());
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 202) << "try " << i << ": " << r->body;
    EXPECT_EQ(wait_finished(*client_, id)["state"], "canceled");
  }
}

TEST_F(ServerTest, ListPagesNewestFirstAndFiltersByState) {
  start();
  std::vector<std::string> ids;
  for (int i = 0; i < 3; ++i) ids.push_back(submit("{\"seed\": " + std::to_string(12 + i) + "}"));
  for (const std::string& id : ids) wait_finished(*client_, id);
  const json page1 = body_of(client_->Get("/v1/jobs?limit=2"));
  ASSERT_EQ(page1["jobs"].size(), 2u);
  EXPECT_EQ(page1["jobs"][0]["id"], ids[2]);
  EXPECT_EQ(page1["jobs"][1]["id"], ids[1]);
  ASSERT_TRUE(page1["next_cursor"].is_string());
  const json page2 = body_of(
      client_->Get(("/v1/jobs?limit=2&cursor=" + page1["next_cursor"].get<std::string>()).c_str()));
  ASSERT_EQ(page2["jobs"].size(), 1u);
  EXPECT_EQ(page2["jobs"][0]["id"], ids[0]);
  EXPECT_TRUE(page2["next_cursor"].is_null());
  const json failed = body_of(client_->Get("/v1/jobs?state=failed"));  // seed 13 fails
  ASSERT_EQ(failed["jobs"].size(), 1u);
  EXPECT_EQ(failed["jobs"][0]["id"], ids[1]);
}

TEST_F(ServerTest, ApiKeysGuardEveryRouteButHealthAndSeparateJobs) {
  start([](ServerConfig& c) { c.api_keys = {"key-one", "key-two"}; });
  const httplib::Headers one = {{"Authorization", "Bearer key-one"}};
  const httplib::Headers two = {{"Authorization", "Bearer key-two"}};
  auto anonymous = client_->Post("/v1/jobs", job_form());
  expect_problem(anonymous, 401, "unauthenticated");
  EXPECT_EQ(anonymous->get_header_value("WWW-Authenticate"), "Bearer");
  expect_problem(client_->Get("/v1/jobs", {{"Authorization", "Bearer key-three"}}), 401,
                 "unauthenticated");
  expect_problem(client_->Get("/metrics"), 401, "unauthenticated");
  EXPECT_EQ(client_->Get("/healthz")->status, 200);
  EXPECT_EQ(client_->Get("/readyz")->status, 200);

  const std::string id = submit("", one);
  EXPECT_EQ(client_->Get(("/v1/jobs/" + id).c_str(), one)->status, 200);
  expect_problem(client_->Get(("/v1/jobs/" + id).c_str(), two), 404, "not_found");
  expect_problem(client_->Delete(("/v1/jobs/" + id).c_str(), two), 404, "not_found");
  EXPECT_EQ(body_of(client_->Get("/v1/jobs", one))["jobs"].size(), 1u);
  EXPECT_TRUE(body_of(client_->Get("/v1/jobs", two))["jobs"].empty());
  EXPECT_EQ(wait_finished(*client_, id, 500, one)["state"], "succeeded");
}

TEST_F(ServerTest, CorsAllowsOnlyListedOrigins) {
  start([](ServerConfig& c) { c.cors_origins = {"http://app.example"}; });
  auto preflight = client_->Options(
      "/v1/jobs", {{"Origin", "http://app.example"}, {"Access-Control-Request-Method", "POST"}});
  ASSERT_TRUE(preflight);
  EXPECT_EQ(preflight->status, 204);
  EXPECT_EQ(preflight->get_header_value("Access-Control-Allow-Origin"), "http://app.example");
  EXPECT_NE(preflight->get_header_value("Access-Control-Allow-Headers").find("Idempotency-Key"),
            std::string::npos);
  auto get = client_->Get("/v1/jobs", {{"Origin", "http://app.example"}});
  EXPECT_EQ(get->get_header_value("Access-Control-Allow-Origin"), "http://app.example");
  auto other = client_->Get("/v1/jobs", {{"Origin", "http://evil.example"}});
  EXPECT_EQ(other->status, 200);
  EXPECT_FALSE(other->has_header("Access-Control-Allow-Origin"));
  auto other_preflight = client_->Options("/v1/jobs", {{"Origin", "http://evil.example"}});
  EXPECT_FALSE(other_preflight->has_header("Access-Control-Allow-Origin"));
}

TEST_F(ServerTest, HealthReadinessAndMetrics) {
  std::atomic<bool> ready{false};
  start({}, testing::fake_job, [&] {
    if (!ready) throw Error(ErrorCode::kAssetMissing, "models not installed");
  });
  EXPECT_EQ(body_of(client_->Get("/healthz"))["status"], "ok");
  expect_problem(client_->Get("/readyz"), 503, "unavailable");
  ready = true;
  EXPECT_EQ(client_->Get("/readyz")->status, 200);
  const std::string id = submit();
  wait_finished(*client_, id);
  client_->Get("/v1/nowhere");
  client_->Get("/nowhere.js");  // outside the API: a (missing) file of the web app
  // A request is counted after its response is sent, each on its own server thread: poll until
  // both 404s show up.
  const auto both_counted = [](const std::string& body) {
    return body.find("route=\"web\"") != std::string::npos &&
           body.find("route=\"other\"") != std::string::npos;
  };
  auto res = client_->Get("/metrics");
  for (int i = 0; i < 300 && res && !both_counted(res->body); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
    res = client_->Get("/metrics");
  }
  const std::string& m = res->body;
  EXPECT_NE(m.find("portrait3d_jobs{state=\"succeeded\"} 1\n"), std::string::npos) << m;
  EXPECT_NE(m.find("portrait3d_queue_depth 0\n"), std::string::npos);
  EXPECT_NE(m.find("portrait3d_stage_duration_seconds_count{stage=\"texture\"} 1\n"),
            std::string::npos);
  EXPECT_NE(
      m.find(
          "portrait3d_http_requests_total{route=\"/v1/jobs\",method=\"POST\",status=\"202\"} 1\n"),
      std::string::npos);
  EXPECT_NE(m.find("route=\"other\",method=\"GET\",status=\"404\""), std::string::npos) << m;
  EXPECT_NE(m.find("route=\"web\",method=\"GET\",status=\"404\""), std::string::npos) << m;
}

TEST_F(ServerTest, FinishedJobsExpireAfterTheRetentionTime) {
  start([](ServerConfig& c) { c.retention_s = 0.3; });
  const std::string id = submit();
  EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  bool gone = false;
  for (int i = 0; i < 200 && !gone; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    gone = client_->Get(("/v1/jobs/" + id).c_str())->status == 404;
  }
  EXPECT_TRUE(gone);
  EXPECT_FALSE(fs::exists(dir_.path() / "jobs" / id));
}

TEST_F(ServerTest, ShutdownRequeuesUnfinishedJobsAndTheNextStartRunsThem) {
  start([](ServerConfig& c) { c.shutdown_grace_s = 0.1; });
  const std::string long_job = submit(R"({"iterations": 1000})");
  const std::string queued = submit();
  ASSERT_TRUE(wait_state(*client_, long_job, "running"));
  EXPECT_TRUE(server_->shutdown());
  server_.reset();
  // Same data dir, quick jobs: the requeued one must not count the cut-short attempt.
  start({}, [](const JobInput& input, const ProgressFn& progress, const std::atomic<bool>& cancel) {
    JobInput quick = input;
    quick.params.iterations = 2;
    return testing::fake_job(quick, progress, cancel);
  });
  const json first = wait_finished(*client_, long_job);
  EXPECT_EQ(first["state"], "succeeded");
  EXPECT_EQ(first["attempts"], 1);
  EXPECT_EQ(wait_finished(*client_, queued)["state"], "succeeded");
}

TEST_F(ServerTest, ShuttingDownServerRefusesNewJobs) {
  start([](ServerConfig& c) { c.shutdown_grace_s = 2; });
  const std::string long_job = submit(R"({"iterations": 40})");
  ASSERT_TRUE(wait_state(*client_, long_job, "running"));
  std::thread stopper([&] { server_->shutdown(); });
  int status = 0;
  for (int i = 0; i < 100 && status != 503; ++i) {
    auto res = client_->Post("/v1/jobs", job_form());
    status = res ? res->status : -1;
    if (status == 503) expect_problem(res, 503, "unavailable");
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  stopper.join();
  EXPECT_EQ(status, 503);
}

}  // namespace
}  // namespace p3d::server
