// Driving videos over real loopback HTTP, in both store modes (SQLite; PostgreSQL on the
// suite's server, the ctest fixture "postgres"), with the fake job standing in for the
// pipeline (tests/server/fake_job.h: its artifacts quote the inputs it was handed): the
// `driving` part of POST /v1/jobs checked at upload and handed to the job with the configured
// limits, and POST /v1/jobs/{id}/animations, whose job starts from its parent's rig.json and
// texture.png.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "pipeline/core/sha256.h"
#include "server/config.h"
#include "server/server.h"
#include "tests/server/fake_job.h"
#include "tests/server/server_support.h"
#include "tests/support/test_postgres.h"

namespace p3d::server {
namespace {

using nlohmann::json;
using p3d::testing::body_of;
using p3d::testing::job_form;
using p3d::testing::wait_finished;
using p3d::testing::wait_state;
namespace fs = std::filesystem;

// A video of the fuzz corpus: 160 x 120 VP8, a few frames.
std::string corpus_video(const std::string& name) {
  return testing::read_text(fs::path(P3D_SOURCE_DIR) / "tests/fuzz/corpus/video" / name);
}

httplib::MultipartFormDataItems with_driving(httplib::MultipartFormDataItems form,
                                             const std::string& video) {
  form.push_back({"driving", video, "driving.webm", "video/webm"});
  return form;
}

httplib::MultipartFormDataItems driving_only(const std::string& video) {
  return with_driving({}, video);
}

void expect_problem(const httplib::Result& res, int status, const std::string& code,
                    const std::string& field = "") {
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, status) << res->body;
  EXPECT_EQ(res->get_header_value("Content-Type"), "application/problem+json");
  const json body = body_of(res);
  EXPECT_EQ(body.value("code", ""), code) << res->body;
  if (!field.empty()) {
    EXPECT_EQ(body.value("field", ""), field) << res->body;
  }
}

class DrivingTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    store_ = GetParam() == "sqlite" ? "sqlite" : testing::fresh_postgres_database();
  }

  void start(const std::function<void(ServerConfig&)>& adjust = {}) {
    ServerConfig c;
    c.port = 0;
    c.data_dir = dir_.path() / "data";
    c.store = store_;
    c.workers = 1;
    c.worker_threads = 1;
    c.queue_size = 8;
    c.shutdown_grace_s = 2;
    c.video.max_frames = 50;
    c.video.max_seconds = 20;
    if (adjust) adjust(c);
    config_ = c;
    server_ = std::make_unique<Server>(c, testing::fake_job, [] {});
    server_->start();
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_read_timeout(30);
  }

  // A succeeded stylization with `seed`; its id.
  std::string stylize(int seed) {
    auto res = client_->Post("/v1/jobs", job_form(json{{"seed", seed}}.dump()));
    EXPECT_TRUE(res && res->status == 202) << (res ? res->body : "no answer");
    const std::string id = body_of(res).value("id", "");
    EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded");
    return id;
  }

  std::string artifact(const std::string& id, const std::string& name) {
    auto res = client_->Get(("/v1/jobs/" + id + "/artifacts/" + name).c_str());
    EXPECT_TRUE(res && res->status == 200) << id << " " << name;
    return res ? res->body : "";
  }

  std::string animations(const std::string& id) { return "/v1/jobs/" + id + "/animations"; }

  testing::TempDir dir_;
  std::string store_;
  ServerConfig config_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<httplib::Client> client_;
};

TEST_P(DrivingTest, TheDrivingPartIsStoredAndHandedToTheJobWithTheLimits) {
  start([](ServerConfig& c) { c.video.max_pixels = 200000; });
  const std::string video = corpus_video("tiny.webm");
  auto res = client_->Post("/v1/jobs", with_driving(job_form(R"({"seed": 4})"), video));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const json accepted = body_of(res);
  EXPECT_EQ(accepted["kind"], "stylize");
  EXPECT_FALSE(accepted.contains("parent"));
  const std::string id = accepted["id"];
  const json job = wait_finished(*client_, id);
  ASSERT_EQ(job["state"], "succeeded") << job.dump();
  // The job read the very bytes uploaded, stored under the sniffed type's extension.
  EXPECT_EQ(artifact(id, "reenactment.webm"), video);
  auto clip = client_->Get(("/v1/jobs/" + id + "/artifacts/reenactment.webm").c_str());
  EXPECT_EQ(clip->get_header_value("Content-Type"), "video/webm");
  const json result = json::parse(artifact(id, "result.json"));
  EXPECT_EQ(result["reenactment"]["video"], "driving.webm");
  EXPECT_EQ(result["reenactment"]["max_pixels"], 200000);
  EXPECT_EQ(result["reenactment"]["max_frames"], 50);
  EXPECT_EQ(result["reenactment"]["max_seconds"], 20);
  EXPECT_EQ(result["reenactment"]["max_bytes"], config_.video.max_bytes);
  // An MP4 is kept as one.
  auto mp4 = client_->Post("/v1/jobs", with_driving(job_form(), corpus_video("tiny.mp4")));
  ASSERT_TRUE(mp4);
  ASSERT_EQ(mp4->status, 202) << mp4->body;
  const std::string mp4_id = body_of(mp4)["id"];
  ASSERT_EQ(wait_finished(*client_, mp4_id)["state"], "succeeded");
  EXPECT_EQ(json::parse(artifact(mp4_id, "result.json"))["reenactment"]["video"], "driving.mp4");
  // Without the part the job gets no video.
  const std::string plain = stylize(5);
  EXPECT_FALSE(json::parse(artifact(plain, "result.json")).contains("reenactment"));
}

TEST_P(DrivingTest, AnAnimationStartsFromItsParentsRigAndTexture) {
  start();
  const std::string parent = stylize(6);
  const std::string video = corpus_video("tiny.webm");
  auto res = client_->Post(animations(parent).c_str(), {{"Idempotency-Key", "anim-1"}},
                           driving_only(video));
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;
  const json accepted = body_of(res);
  const std::string id = accepted["id"];
  EXPECT_NE(id, parent);
  EXPECT_EQ(res->get_header_value("Location"), "/v1/jobs/" + id);
  EXPECT_EQ(accepted["kind"], "animation");
  EXPECT_EQ(accepted["parent"], parent);
  EXPECT_EQ(accepted["params"]["seed"], 6) << "the parent's parameters";

  const json job = wait_finished(*client_, id);
  ASSERT_EQ(job["state"], "succeeded") << job.dump();
  EXPECT_EQ(job["kind"], "animation");
  EXPECT_EQ(job["parent"], parent);
  const json animation = json::parse(artifact(id, "animation.json"));
  EXPECT_EQ(animation["rig"], artifact(parent, "rig.json"));
  EXPECT_EQ(animation["rig"], R"({"rig of seed": 6})");
  EXPECT_EQ(animation["texture_sha256"], core::sha256_hex(artifact(parent, "texture.png")));
  EXPECT_EQ(animation["texture_sha256"], core::sha256_hex(testing::fake_texture(6)));
  EXPECT_EQ(artifact(id, "reenactment.webm"), video);

  // A retry with the same key is the same job, also once the parent is gone.
  ASSERT_EQ(client_->Delete(("/v1/jobs/" + parent).c_str())->status, 204);
  auto replay = client_->Post(animations(parent).c_str(), {{"Idempotency-Key", "anim-1"}},
                              driving_only(video));
  ASSERT_TRUE(replay);
  EXPECT_EQ(replay->status, 202) << replay->body;
  EXPECT_EQ(body_of(replay)["id"], id);
  EXPECT_EQ(replay->get_header_value("Idempotent-Replayed"), "true");
  // The animation's inputs are its own copies: it is listed with its kind after the parent
  // was deleted.
  const json listed = body_of(client_->Get("/v1/jobs"))["jobs"];
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0]["kind"], "animation");
}

TEST_P(DrivingTest, OnlyASucceededStylizationCanBeAnimated) {
  start([](ServerConfig& c) { c.queue_size = 1; });
  const std::string video = corpus_video("tiny.webm");
  expect_problem(
      client_->Post(animations("0123456789abcdef0123456789abcdef").c_str(), driving_only(video)),
      404, "not_found");
  const std::string failed = body_of(client_->Post("/v1/jobs", job_form(R"({"seed": 13})")))["id"];
  ASSERT_EQ(wait_finished(*client_, failed)["state"], "failed");
  expect_problem(client_->Post(animations(failed).c_str(), driving_only(video)), 409, "conflict");
  const std::string parent = stylize(2);
  expect_problem(client_->Post(animations(parent).c_str(), driving_only("")), 422, "invalid_video",
                 "driving");
  expect_problem(client_->Post(animations(parent).c_str(), "{}", "application/json"), 415,
                 "unsupported_media_type");
  expect_problem(client_->Post(animations(parent).c_str(), with_driving(job_form(), video)), 422,
                 "invalid_argument", "content");
  expect_problem(client_->Post(animations(parent).c_str(), driving_only("not a video at all")), 422,
                 "invalid_video", "driving");
  const std::string animation =
      body_of(client_->Post(animations(parent).c_str(), driving_only(video)))["id"];
  ASSERT_EQ(wait_finished(*client_, animation)["state"], "succeeded");
  expect_problem(client_->Post(animations(animation).c_str(), driving_only(video)), 422,
                 "invalid_argument");

  // A running parent, then the queue's limit (one queued job) as for POST /v1/jobs.
  const std::string running =
      body_of(client_->Post("/v1/jobs", job_form(R"({"iterations": 400})")))["id"];
  ASSERT_TRUE(wait_state(*client_, running, "running"));
  auto refused = client_->Post(animations(running).c_str(), driving_only(video));
  expect_problem(refused, 409, "conflict");
  EXPECT_NE(body_of(refused)["detail"].get<std::string>().find("once it has succeeded"),
            std::string::npos);
  auto queued = client_->Post(animations(parent).c_str(), driving_only(video));
  ASSERT_EQ(queued->status, 202) << queued->body;
  auto full = client_->Post(animations(parent).c_str(), driving_only(video));
  expect_problem(full, 429, "queue_full");
  EXPECT_FALSE(full->get_header_value("Retry-After").empty());
  client_->Delete(("/v1/jobs/" + running).c_str());
}

TEST_P(DrivingTest, AJobOfAnotherKeyCannotBeAnimated) {
  start([](ServerConfig& c) { c.api_keys = {"key-a", "key-b"}; });
  const httplib::Headers a = {{"Authorization", "Bearer key-a"}};
  const httplib::Headers b = {{"Authorization", "Bearer key-b"}};
  auto res = client_->Post("/v1/jobs", a, job_form());
  ASSERT_EQ(res->status, 202) << res->body;
  const std::string parent = body_of(res)["id"];
  ASSERT_EQ(wait_finished(*client_, parent, 500, a)["state"], "succeeded");
  const std::string video = corpus_video("tiny.webm");
  expect_problem(client_->Post(animations(parent).c_str(), b, driving_only(video)), 404,
                 "not_found");
  auto mine = client_->Post(animations(parent).c_str(), a, driving_only(video));
  ASSERT_EQ(mine->status, 202) << mine->body;
}

INSTANTIATE_TEST_SUITE_P(Stores, DrivingTest, ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

// The checks at upload do not depend on the store.
class DrivingUploadTest : public DrivingTest {};

TEST_P(DrivingUploadTest, BadVideosAreRefusedAtUploadNamingThePart) {
  start([](ServerConfig& c) { c.video.max_bytes = 4000; });
  const std::string video = corpus_video("tiny.webm");
  const auto post = [&](const std::string& bytes) {
    return client_->Post("/v1/jobs", with_driving(job_form(), bytes));
  };
  expect_problem(post("just some text, not a video"), 422, "invalid_video", "driving");
  expect_problem(post(corpus_video("cut.webm")), 422, "invalid_video", "driving");
  expect_problem(post(corpus_video("ftyp_garbage.mp4")), 422, "invalid_video", "driving");
  expect_problem(post(video + std::string(4000, '\0')), 413, "video_too_large", "driving");
  server_.reset();
  start([](ServerConfig& c) { c.video.max_frames = 1; });
  expect_problem(post(video), 413, "video_too_large", "driving");
  server_.reset();
  start([](ServerConfig& c) { c.video.max_seconds = 0.01; });
  auto too_long = post(video);
  expect_problem(too_long, 413, "video_too_large", "driving");
  EXPECT_NE(body_of(too_long)["detail"].get<std::string>().find("lasts over"), std::string::npos)
      << too_long->body;
  // Nothing was accepted along the way.
  EXPECT_TRUE(body_of(client_->Get("/v1/jobs"))["jobs"].empty());
}

TEST_P(DrivingUploadTest, LimitsShowTheVideoLimits) {
  start([](ServerConfig& c) {
    c.video.max_bytes = 12345678;
    c.video.max_pixels = 640 * 480;
  });
  const json limits = body_of(client_->Get("/v1/limits"))["video"];
  EXPECT_EQ(limits["max_bytes"], 12345678);
  EXPECT_EQ(limits["max_seconds"], 20);
  EXPECT_EQ(limits["max_frames"], 50);
  EXPECT_EQ(limits["max_pixels"], 640 * 480);
  EXPECT_EQ(limits["media_types"], json({"video/mp4", "video/quicktime", "video/webm"}));
}

INSTANTIATE_TEST_SUITE_P(Sqlite, DrivingUploadTest, ::testing::Values("sqlite"),
                         [](const auto& info) { return info.param; });

TEST(DrivingConfigTest, VideoLimitsComeFromFlagsAndEnvironment) {
  setenv("PORTRAIT3D_MAX_VIDEO_FRAMES", "300", 1);
  const ServerConfig c = load_config([](const std::string& flag) -> std::optional<std::string> {
    if (flag == "max-video-bytes") return "8M";
    if (flag == "max-video-seconds") return "1m";
    if (flag == "max-video-pixels") return "921600";
    return std::nullopt;
  });
  unsetenv("PORTRAIT3D_MAX_VIDEO_FRAMES");
  EXPECT_EQ(c.video.max_bytes, 8 << 20);
  EXPECT_DOUBLE_EQ(c.video.max_seconds, 60);
  EXPECT_EQ(c.video.max_frames, 300);
  EXPECT_EQ(c.video.max_pixels, 921600);
  // A body may hold both images and the video at their limits.
  EXPECT_EQ(max_request_bytes(c), 2 * c.max_upload_bytes + (8 << 20) + (1 << 20));
  // The worker decodes under them too.
  const ServerConfig worker = load_config(
      [](const std::string& flag) -> std::optional<std::string> {
        if (flag == "max-video-frames") return "10";
        return std::nullopt;
      },
      true);
  EXPECT_EQ(worker.video.max_frames, 10);
  EXPECT_THROW(load_config([](const std::string& flag) -> std::optional<std::string> {
                 if (flag == "max-video-seconds") return "0s";
                 return std::nullopt;
               }),
               Error);
}

}  // namespace
}  // namespace p3d::server
