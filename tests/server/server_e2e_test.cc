// End to end through the real `portrait3d serve` executable and the real pipeline: submit a
// job with the fast preset (reduced further for CI), follow its events, kill -9 the server
// while the job runs, start it again on the same data dir, see the job re-run (its documented
// fate) and succeed, download model.glb, validate it with the Khronos validator, and stop the
// server with SIGTERM. And: libpng's own stderr warnings arrive in the JSON log.

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <algorithm>
#include <fstream>

#include "tests/server/server_support.h"
#include "tests/server/service_process.h"
#include "tests/support/run_process.h"

namespace p3d::server {
namespace {

using p3d::testing::body_of;
using p3d::testing::job_form;
using p3d::testing::json_log_lines;
using p3d::testing::read_file;
using p3d::testing::ServiceProcess;
using p3d::testing::wait_finished;
namespace fs = std::filesystem;

const fs::path kPhotos = fs::path(P3D_SOURCE_DIR) / ".deps/test-photos";

// Starts `portrait3d serve --port 0` and waits until its JSON log names the bound port.
std::unique_ptr<ServiceProcess> serve(const fs::path& data_dir, const fs::path& log_file) {
  auto p = std::make_unique<ServiceProcess>(
      std::vector<std::string>{"--threads", "2", "serve", "--port", "0", "--data-dir",
                               data_dir.string(), "--workers", "1"},
      log_file);
  p->wait_listening();  // model loading takes seconds
  return p;
}

uint32_t crc32(const std::string& bytes) {
  uint32_t c = 0xffffffffu;
  for (const unsigned char b : bytes) {
    c ^= b;
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1)));
  }
  return ~c;
}

std::string big_endian(uint32_t v) {
  return {char(v >> 24), char(v >> 16), char(v >> 8), char(v)};
}

// A PNG whose iCCP chunk holds a 4-byte "profile" (zlib, one stored block): libpng decodes the
// image and warns "libpng warning: iCCP: too short" on stderr itself.
std::string png_with_bad_icc_profile() {
  const std::string png = p3d::testing::test_image(128, 128, ".png");
  const std::string data = std::string("bad profile\0\0", 13) + std::string(
                                                                    "\x78\x01\x01\x04\x00\xfb\xff"
                                                                    "abcd\x03\xd8\x01\x8b",
                                                                    15);
  const std::string chunk =
      big_endian(uint32_t(data.size())) + "iCCP" + data + big_endian(crc32("iCCP" + data));
  return png.substr(0, 33) + chunk + png.substr(33);  // right after the 8-byte signature + IHDR
}

TEST(ServerEndToEndTest, LibraryStderrWarningsAreJsonLogLines) {
  testing::TempDir dir;
  const fs::path log = dir.path() / "serve.log";
  const auto server = serve(dir.path() / "data", log);
  ASSERT_GT(server->port(), 0) << server->log();
  httplib::Client client("127.0.0.1", server->port());
  const std::string png = png_with_bad_icc_profile();
  auto res = client.Post("/v1/jobs", job_form(R"({"preset": "fast"})", png, png));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;  // decoded at submission, with libpng's warnings
  const auto job = wait_finished(client, body_of(res)["id"], 1500);
  EXPECT_EQ(job["state"], "failed") << job.dump();  // a gradient has no face
  server->signal(SIGTERM);
  const auto status = server->wait_exit(std::chrono::seconds(60));
  ASSERT_TRUE(status) << "still running after SIGTERM";
  EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0) << *status;

  int warnings = 0;
  for (const auto& line : json_log_lines(read_file(log))) {
    if (!line.is_object() || line.value("msg", "").find("iCCP") == std::string::npos) continue;
    ++warnings;
    EXPECT_EQ(line["level"], "warning") << line;
    EXPECT_EQ(line["library"], "libpng") << line;
    EXPECT_EQ(line["stream"], "stderr") << line;
    EXPECT_EQ(line["msg"].get<std::string>().rfind("libpng warning: iCCP: ", 0), 0) << line;
  }
  EXPECT_GE(warnings, 2) << read_file(log);  // content and style, at least
}

TEST(ServerEndToEndTest, RealJobSurvivesKill9AndYieldsAValidModel) {
  if (!fs::exists(kPhotos / "grace_hopper.jpg")) GTEST_SKIP() << "run deploy/install_test_data.sh";
  const auto help = p3d::testing::run_portrait3d("serve --help");
  ASSERT_EQ(help.status, 0) << help.output;
  ASSERT_NE(help.output.find("PORTRAIT3D_DATA_DIR"), std::string::npos) << help.output;

  testing::TempDir dir;
  const fs::path data = dir.path() / "data", log = dir.path() / "serve.log";
  auto first = serve(data, log);
  ASSERT_GT(first->port(), 0) << first->log();
  httplib::Client client("127.0.0.1", first->port());
  client.set_read_timeout(60);
  EXPECT_EQ(client.Get("/readyz")->status, 200);

  const std::string params =
      R"({"preset": "fast", "iterations": 8, "view_size": 96, "texture_size": 256, "seed": 1})";
  auto res = client.Post("/v1/jobs", job_form(params, read_file(kPhotos / "grace_hopper.jpg"),
                                              read_file(kPhotos / "astronaut.png")));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const std::string id = body_of(res)["id"];

  // Follow the events until the job is in its texture stage, then kill the server without
  // warning. Not merely "running": the server reports a job as running as soon as a worker takes
  // it, before the store records the attempt, and a kill in that gap leaves a queued job whose
  // re-run is attempt 1. An event with attempts 1 was read from the store after the attempt was
  // recorded. Stage "texture" first shows after iteration 1 of 8 (every iteration reports, and
  // the stream writes each change it wakes to), so 7 iterations, the final scores and the export
  // (seconds of work) are still ahead, against microseconds from reading the event to kill().
  std::string stream;
  size_t parsed = 0;
  nlohmann::json last;
  const auto in_texture = [](const nlohmann::json& job) {
    return job.value("state", "") == "running" && job.value("attempts", 0) == 1 &&
           job.value("stage", "") == "texture";
  };
  client.Get(("/v1/jobs/" + id + "/events").c_str(), [&](const char* data, size_t n) {
    stream.append(data, n);
    for (size_t end; (end = stream.find("\n\n", parsed)) != std::string::npos; parsed = end + 2) {
      const size_t at = stream.find("data: ", parsed);
      if (at < end)
        last = nlohmann::json::parse(stream.substr(at + 6, end - at - 6), nullptr, false);
      if (in_texture(last)) return false;
    }
    return true;
  });
  ASSERT_TRUE(in_texture(last)) << stream;
  // Once the geometry is done the landmark pictures are shown, before the texture stage.
  ASSERT_TRUE(last["live"].is_object()) << last.dump();
  EXPECT_EQ(last["live"]["pictures"][0]["name"], "landmarks_content.png") << last.dump();
  EXPECT_EQ(last["live"]["pictures"][1]["name"], "landmarks_style.png") << last.dump();
  first->kill9();

  const auto second = serve(data, log);
  ASSERT_GT(second->port(), 0) << second->log();
  httplib::Client again("127.0.0.1", second->port());
  again.set_read_timeout(60);
  std::string events;
  auto followed =
      again.Get(("/v1/jobs/" + id + "/events").c_str(), [&](const char* data, size_t n) {
        events.append(data, n);
        return events.size() < (8 << 20);
      });
  ASSERT_TRUE(followed) << httplib::to_string(followed.error()) << "\n" << events;
  EXPECT_NE(events.find("event: progress"), std::string::npos);
  // The texture's preview is announced while the job runs (at iterations 0 and 8 of 8).
  EXPECT_NE(events.find("/artifacts/preview.png?v="), std::string::npos) << events;
  // Writes 1 and 2 are the landmark pictures, 3 and 4 the previews: a picture's URL changes only
  // with its own writes, so a client fetches the landmarks once.
  EXPECT_NE(events.find("/artifacts/landmarks_content.png?v=1\""), std::string::npos) << events;
  EXPECT_NE(events.find("/artifacts/preview.png?v=4\""), std::string::npos) << events;
  EXPECT_EQ(events.find("/artifacts/landmarks_content.png?v=4\""), std::string::npos) << events;
  const auto job = wait_finished(again, id, 3000);
  ASSERT_EQ(job["state"], "succeeded") << job.dump() << "\n" << read_file(log);
  EXPECT_EQ(job["attempts"], 2);
  EXPECT_NE(second->log().find("interrupted job requeued after attempt 1"), std::string::npos)
      << second->log();
  EXPECT_TRUE(job["stage_seconds"].contains("texture"));

  auto glb = again.Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str());
  ASSERT_TRUE(glb);
  ASSERT_EQ(glb->status, 200);
  EXPECT_EQ(glb->get_header_value("Content-Type"), "model/gltf-binary");
  const fs::path model = dir.path() / "model.glb";
  std::ofstream(model, std::ios::binary) << glb->body;
  const auto validated = p3d::testing::run_process(
      "node " + std::string(P3D_SOURCE_DIR) + "/tests/node/gltf_validate.mjs " + model.string());
  EXPECT_EQ(validated.status, 0) << validated.output;
  for (const std::string name : {"texture.png", "texture_content.png", "views.png", "portrait.png",
                                 "portrait_views.png", "result.json", "landmarks.json",
                                 "preview.png", "landmarks_content.png", "landmarks_style.png"}) {
    auto a = again.Get(("/v1/jobs/" + id + "/artifacts/" + name).c_str());
    EXPECT_EQ(a->status, 200) << name;
  }
  // The whole portrait is on by default: the fast preset's long side, shortened with the job.
  const auto result = nlohmann::json::parse(
      again.Get(("/v1/jobs/" + id + "/artifacts/result.json").c_str())->body, nullptr, false);
  EXPECT_EQ(result["portrait"]["file"], "portrait.png") << result["portrait"].dump();
  EXPECT_EQ(
      std::max(result["portrait"]["width"].get<int>(), result["portrait"]["height"].get<int>()),
      512);
  EXPECT_EQ(result["portrait"]["optimize"]["iterations"], 4);
  EXPECT_TRUE(result["portrait"]["scores"].contains("identity_cosine"))
      << result["portrait"].dump();
  EXPECT_TRUE(result["stage_seconds"].contains("portrait"));
  // And its bust, a valid model too.
  EXPECT_EQ(result["bust"]["file"], "portrait.glb") << result["bust"].dump();
  EXPECT_GT(result["bust"]["coverage_ratio"].get<double>(), 1.5) << result["bust"].dump();
  auto bust = again.Get(("/v1/jobs/" + id + "/artifacts/portrait.glb").c_str());
  ASSERT_EQ(bust->status, 200);
  const fs::path bust_file = dir.path() / "portrait.glb";
  std::ofstream(bust_file, std::ios::binary) << bust->body;
  const auto bust_valid =
      p3d::testing::run_process("node " + std::string(P3D_SOURCE_DIR) +
                                "/tests/node/gltf_validate.mjs " + bust_file.string());
  EXPECT_EQ(bust_valid.status, 0) << bust_valid.output;
  // Every log line is a JSON object (libpng's own warnings about astronaut.png's ICC profile
  // too); the job's lines carry its id.
  int with_id = 0;
  for (const auto& j : json_log_lines(read_file(log)))
    with_id += j.is_object() && j.value("job_id", "") == id;
  EXPECT_GT(with_id, 3);

  second->signal(SIGTERM);
  const auto status = second->wait_exit(std::chrono::seconds(60));
  ASSERT_TRUE(status) << "still running after SIGTERM";
  EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0) << *status;
}

}  // namespace
}  // namespace p3d::server
