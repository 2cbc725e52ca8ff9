// The web app's files as the service serves them (server/web_app.h): media types, ETags and
// caching, the Content-Security-Policy, no way out of the folder, no key needed for them; and
// what the page relies on from the API: GET /v1/limits, pictures of a running job
// (JobProgress::pictures) and event ids that a reconnecting stream resumes from.

#include <gtest/gtest.h>

#include <fstream>

#include "proto/error.h"
#include "server/server.h"
#include "server/web_app.h"
#include "tests/server/fake_job.h"
#include "tests/server/server_support.h"

namespace p3d::server {
namespace {

using nlohmann::json;
using p3d::testing::body_of;
using p3d::testing::job_form;
using p3d::testing::wait_finished;
using p3d::testing::write_text;
namespace fs = std::filesystem;

// A job that shows a picture, then waits until the test has looked at it (or is canceled), for
// at most a minute: a loaded machine may take seconds to get there.
struct PictureJob {
  std::atomic<bool> looked{false};
  JobOutcome run(const JobInput& input, const ProgressFn& progress,
                 const std::atomic<bool>& cancel) {
    write_text(input.output_dir / "preview.png", "first preview");
    JobProgress p;
    p.stage = "texture";
    p.step = 3;
    p.steps = 8;
    p.fraction = 0.5;
    p.pictures = {{"preview.png", 1}};
    p.pictures_written = 1;
    progress(p);
    for (int i = 0; i < 6000 && !looked && !cancel; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (cancel) throw Error(ErrorCode::kCanceled, "canceled");
    write_text(input.output_dir / "model.glb", "glTF");
    JobOutcome outcome;
    outcome.artifacts = {"model.glb", "preview.png"};
    return outcome;
  }
};

class WebAppTest : public ::testing::Test {
 protected:
  void SetUp() override {
    web_ = dir_.path() / "web";
    write_text(web_ / "index.html", "<!doctype html><title>p</title>");
    write_text(web_ / "app.js", "export const x = 1;");
    write_text(web_ / "style.css", "body { color: black; }");
    write_text(web_ / "vendor/model-viewer-4.4.0.min.js", "/* viewer */");
    write_text(dir_.path() / "secret.txt", "outside the web folder");
  }

  void start(const std::function<void(ServerConfig&)>& adjust = {}) {
    ServerConfig c;
    c.port = 0;
    c.data_dir = dir_.path() / "data";
    c.workers = 1;
    c.worker_threads = 1;
    c.web_dir = web_;
    if (adjust) adjust(c);
    server_ = std::make_unique<Server>(
        c,
        [this](const JobInput& input, const ProgressFn& progress, const std::atomic<bool>& cancel) {
          return job_.run(input, progress, cancel);
        },
        [] {});
    server_->start();
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_read_timeout(10);
  }

  // Lets a job still waiting to be looked at end, so shutting the server down does not wait.
  void TearDown() override { job_.looked = true; }

  // Polls the job until it reports pictures (`live` set); returns it as last seen.
  json wait_live(const std::string& id) {
    json job;
    for (int i = 0; i < 500 && job["live"].is_null(); ++i) {
      job = body_of(client_->Get(("/v1/jobs/" + id).c_str()));
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return job;
  }

  testing::TempDir dir_;
  fs::path web_;
  PictureJob job_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<httplib::Client> client_;
};

TEST(WebMediaTypeTest, ByExtension) {
  EXPECT_EQ(web_media_type("/index.html"), "text/html; charset=utf-8");
  EXPECT_EQ(web_media_type("/app.js"), "text/javascript; charset=utf-8");
  EXPECT_EQ(web_media_type("/style.css"), "text/css; charset=utf-8");
  EXPECT_EQ(web_media_type("/favicon.svg"), "image/svg+xml");
  EXPECT_EQ(web_media_type("/README"), "application/octet-stream");
}

TEST(WebPathTest, TheApiIsNotTheWebApp) {
  EXPECT_TRUE(is_web_path("/"));
  EXPECT_TRUE(is_web_path("/app.js"));
  EXPECT_FALSE(is_web_path("/v1/jobs"));
  EXPECT_FALSE(is_web_path("/v1"));
  EXPECT_FALSE(is_web_path("/metrics"));
}

TEST_F(WebAppTest, ServesFilesWithTypeEtagCachingAndPolicy) {
  start();
  auto index = client_->Get("/");
  ASSERT_TRUE(index);
  EXPECT_EQ(index->status, 200);
  EXPECT_EQ(index->body, "<!doctype html><title>p</title>");
  EXPECT_EQ(index->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_EQ(index->get_header_value("Cache-Control"), "no-cache");
  const std::string csp = index->get_header_value("Content-Security-Policy");
  EXPECT_EQ(csp, kWebContentSecurityPolicy);
  EXPECT_NE(csp.find("default-src 'self'"), std::string::npos);
  EXPECT_EQ(csp.find("unsafe-inline"), std::string::npos);
  EXPECT_EQ(index->get_header_value("X-Content-Type-Options"), "nosniff");
  EXPECT_EQ(client_->Get("/index.html")->body, index->body);

  auto script = client_->Get("/app.js");
  EXPECT_EQ(script->get_header_value("Content-Type"), "text/javascript; charset=utf-8");
  EXPECT_EQ(client_->Get("/style.css")->get_header_value("Content-Type"),
            "text/css; charset=utf-8");
  // Vendor files carry their version in their name: a browser may keep them.
  EXPECT_EQ(client_->Get("/vendor/model-viewer-4.4.0.min.js")->get_header_value("Cache-Control"),
            "public, max-age=31536000, immutable");

  const std::string etag = script->get_header_value("ETag");
  ASSERT_EQ(etag.size(), 34u);
  auto again = client_->Get("/app.js", {{"If-None-Match", etag}});
  EXPECT_EQ(again->status, 304);
  EXPECT_TRUE(again->body.empty());
  EXPECT_NE(client_->Get("/style.css")->get_header_value("ETag"), etag);
}

TEST_F(WebAppTest, NothingOutsideTheFolderAndUnknownPathsAreProblems) {
  start();
  for (const char* path : {"/../secret.txt", "/%2e%2e/secret.txt", "/vendor/../../secret.txt",
                           "//etc/passwd", "/missing.js", "/web/index.html"}) {
    auto res = client_->Get(path);
    ASSERT_TRUE(res) << path;
    EXPECT_EQ(res->status, 404) << path;
    EXPECT_EQ(res->get_header_value("Content-Type"), "application/problem+json") << path;
    EXPECT_EQ(res->body.find("outside the web folder"), std::string::npos) << path;
  }
  // A file added after start is not served: the table is read once.
  write_text(web_ / "late.js", "late");
  EXPECT_EQ(client_->Get("/late.js")->status, 404);
}

TEST_F(WebAppTest, MissingFolderSaysHowToInstallIt) {
  start([&](ServerConfig& c) { c.web_dir = dir_.path() / "nowhere"; });
  auto res = client_->Get("/");
  EXPECT_EQ(res->status, 404);
  EXPECT_NE(body_of(res)["detail"].get<std::string>().find("not installed"), std::string::npos);
}

TEST_F(WebAppTest, PageAndLimitsNeedNoKeyButTheApiDoes) {
  start([](ServerConfig& c) {
    c.api_keys = {"key-one"};
    c.max_upload_bytes = 1 << 20;
    c.min_image_side = 40;
  });
  EXPECT_EQ(client_->Get("/")->status, 200);
  EXPECT_EQ(client_->Get("/app.js")->status, 200);
  EXPECT_EQ(client_->Get("/v1/jobs")->status, 401);
  EXPECT_EQ(client_->Get("/metrics")->status, 401);
  auto res = client_->Get("/v1/limits");
  ASSERT_EQ(res->status, 200);
  const json limits = body_of(res);
  EXPECT_EQ(limits["api_key_required"], true);
  EXPECT_EQ(limits["upload"]["max_bytes"], 1 << 20);
  EXPECT_EQ(limits["upload"]["min_side"], 40);
  EXPECT_EQ(limits["params"]["geometry_scale"]["maximum"], 2.0);
  EXPECT_EQ(limits["params"]["likeness_floor"]["default"], 0.9);
  EXPECT_EQ(limits["params"]["style_weight"]["default"], 1.0);
  EXPECT_EQ(limits["params"]["preset"]["default"], "default");
  EXPECT_EQ(limits["params"]["preset"]["choices"], json({"fast", "default", "high"}));
}

TEST_F(WebAppTest, RunningJobShowsItsPicturesAndTheyStayAsArtifacts) {
  start();
  auto posted = client_->Post("/v1/jobs", job_form());
  ASSERT_EQ(posted->status, 202);
  const std::string id = body_of(posted)["id"];
  json job = wait_live(id);
  ASSERT_EQ(job["state"], "running") << job.dump();
  EXPECT_EQ(job["live"]["step"], 3);
  EXPECT_EQ(job["live"]["steps"], 8);
  EXPECT_EQ(job["live"]["pictures_written"], 1);
  const std::string href = job["live"]["pictures"][0]["href"];
  EXPECT_EQ(href, "/v1/jobs/" + id + "/artifacts/preview.png?v=1");
  auto picture = client_->Get(href.c_str());
  ASSERT_EQ(picture->status, 200);
  EXPECT_EQ(picture->body, "first preview");
  EXPECT_EQ(picture->get_header_value("Content-Type"), "image/png");
  EXPECT_EQ(picture->get_header_value("Cache-Control"), "private, no-cache");
  auto same = client_->Get(href.c_str(), {{"If-None-Match", picture->get_header_value("ETag")}});
  EXPECT_EQ(same->status, 304);
  // Only pictures the job reported: not its other files, not other names.
  EXPECT_EQ(client_->Get(("/v1/jobs/" + id + "/artifacts/landmarks_style.png").c_str())->status,
            404);
  EXPECT_EQ(client_->Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str())->status, 404);

  job_.looked = true;
  job = wait_finished(*client_, id);
  ASSERT_EQ(job["state"], "succeeded");
  EXPECT_TRUE(job["live"].is_null());
  auto after = client_->Get(("/v1/jobs/" + id + "/artifacts/preview.png").c_str());
  EXPECT_EQ(after->status, 200);
  EXPECT_EQ(after->body, "first preview");
  EXPECT_EQ(after->get_header_value("Cache-Control"), "private, max-age=3600");
}

// The first `count` events of a stream (their raw text), with optional request headers.
std::vector<std::string> read_events(int port, const std::string& path, size_t count,
                                     const httplib::Headers& headers, int timeout_s) {
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(timeout_s);
  std::vector<std::string> events;
  std::string buffer;
  client.Get(path.c_str(), headers, [&](const char* data, size_t size) {
    buffer.append(data, size);
    for (size_t end; (end = buffer.find("\n\n")) != std::string::npos;) {
      const std::string block = buffer.substr(0, end);
      buffer.erase(0, end + 2);
      if (block.rfind("event:", 0) == 0) events.push_back(block);
    }
    return events.size() < count;
  });
  return events;
}

std::string field_of(const std::string& event, const std::string& name) {
  const size_t at = event.find("\n" + name + ": ");
  if (at == std::string::npos) return "";
  const size_t from = at + name.size() + 3;
  return event.substr(from, event.find('\n', from) - from);
}

TEST_F(WebAppTest, EventsHaveIdsAndAReconnectWithLastEventIdSendsOnlyWhatIsNew) {
  start();
  const std::string id = body_of(client_->Post("/v1/jobs", job_form()))["id"];
  const std::string path = "/v1/jobs/" + id + "/events";
  ASSERT_FALSE(wait_live(id)["live"].is_null());
  const std::vector<std::string> first = read_events(server_->port(), path, 1, {}, 5);
  ASSERT_EQ(first.size(), 1u);
  const std::string event_id = field_of(first[0], "id");
  // The job's version: a number that grows with every change of the job.
  EXPECT_FALSE(event_id.empty());
  EXPECT_EQ(event_id.find_first_not_of("0123456789"), std::string::npos) << event_id;
  EXPECT_EQ(json::parse(field_of(first[0], "data"))["live"]["pictures_written"], 1);

  // Reconnecting with that id: nothing until the job changes, then its end.
  const auto before = std::chrono::steady_clock::now();
  std::thread finish([this] {
    std::this_thread::sleep_for(std::chrono::milliseconds(600));
    job_.looked = true;
  });
  const std::vector<std::string> resumed =
      read_events(server_->port(), path, 1, {{"Last-Event-ID", event_id}}, 10);
  finish.join();
  ASSERT_EQ(resumed.size(), 1u);
  EXPECT_GE(std::chrono::steady_clock::now() - before, std::chrono::milliseconds(500));
  EXPECT_EQ(json::parse(field_of(resumed[0], "data"))["state"], "succeeded");
  EXPECT_EQ(resumed[0].rfind("event: state", 0), 0u);

  // An id this server never sent is ignored: the current state comes at once.
  const std::vector<std::string> fresh =
      read_events(server_->port(), path, 1, {{"Last-Event-ID", "../../etc"}}, 5);
  ASSERT_EQ(fresh.size(), 1u);
  EXPECT_EQ(json::parse(field_of(fresh[0], "data"))["state"], "succeeded");
}

}  // namespace
}  // namespace p3d::server
