// The wire form of jobs, artifacts and problems, and the stable error code names.

#include <gtest/gtest.h>

#include <regex>
#include <set>

#include "proto/error.h"
#include "proto/job_resource.h"

namespace p3d {
namespace {

using nlohmann::json;

TEST(ErrorCodeTest, NamesAreUniqueSnakeCase) {
  std::set<std::string> names;
  for (int c = int(ErrorCode::kInvalidArgument); c <= int(ErrorCode::kBadRequest); ++c) {
    const std::string name = error_code_name(ErrorCode(c));
    EXPECT_TRUE(std::regex_match(name, std::regex("[a-z]+(_[a-z]+)*"))) << name;
    EXPECT_TRUE(names.insert(name).second) << name;
  }
  EXPECT_EQ(std::string(error_code_name(ErrorCode::kQueueFull)), "queue_full");
}

TEST(JobStateTest, NamesRoundTripAndUnknownNamesNameTheField) {
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed,
                     JobState::kCanceled}) {
    EXPECT_EQ(parse_job_state(job_state_name(s), "state"), s);
  }
  EXPECT_TRUE(is_terminal(JobState::kCanceled));
  EXPECT_FALSE(is_terminal(JobState::kRunning));
  try {
    parse_job_state("done", "state");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_EQ(std::string(e.what()).rfind("state: ", 0), 0u) << e.what();
  }
}

TEST(ArtifactTest, OnlyTableNamesArePublished) {
  for (const std::string ok : {"model.glb", "texture.png", "texture_content.png", "views.png",
                               "result.json", "landmarks.json", "views/0.png", "views/17.png"}) {
    EXPECT_TRUE(is_artifact_name(ok)) << ok;
  }
  for (const std::string bad : {"", "../model.glb", "/model.glb", "model.glb/", "views/01.png",
                                "views/a.png", "views/0.png/../../jobs.db", "views/../model.glb",
                                "texture_photo.png", "secret.txt", "views/1234.png"}) {
    EXPECT_FALSE(is_artifact_name(bad)) << bad;
  }
  EXPECT_EQ(artifact_media_type("model.glb"), "model/gltf-binary");
  EXPECT_EQ(artifact_media_type("views/3.png"), "image/png");
  EXPECT_EQ(artifact_media_type("result.json"), "application/json");
  EXPECT_EQ(artifact_etag({"model.glb", 3, std::string(64, 'a')}),
            "\"" + std::string(32, 'a') + "\"");
}

TEST(JobViewTest, SerialisesEveryFieldWithLinks) {
  JobView v;
  v.id = "00112233445566778899aabbccddeeff";
  v.state = JobState::kQueued;
  v.queue_position = 2;
  v.created_ms = 1700000000123;
  json j = job_to_json(v);
  EXPECT_EQ(j["state"], "queued");
  EXPECT_EQ(j["queue_position"], 2);
  EXPECT_EQ(j["created_at"], "2023-11-14T22:13:20.123Z");
  EXPECT_TRUE(j["started_at"].is_null());
  EXPECT_TRUE(j["error"].is_null());
  EXPECT_EQ(j["links"]["events"], "/v1/jobs/" + v.id + "/events");

  v.state = JobState::kFailed;
  v.queue_position.reset();
  v.error = JobFailure{"no_face", "no face in the style image"};
  v.artifacts = {{"views/0.png", 10, std::string(64, 'b')}};
  j = job_to_json(v);
  EXPECT_TRUE(j["queue_position"].is_null());
  EXPECT_EQ(j["error"]["code"], "no_face");
  EXPECT_EQ(j["artifacts"][0]["href"], "/v1/jobs/" + v.id + "/artifacts/views/0.png");
  EXPECT_EQ(j["artifacts"][0]["media_type"], "image/png");
  EXPECT_EQ(j["artifacts"][0]["size"], 10);

  const json page = job_list_to_json({v}, std::string("41"));
  EXPECT_EQ(page["jobs"].size(), 1u);
  EXPECT_EQ(page["next_cursor"], "41");
  EXPECT_TRUE(job_list_to_json({}, std::nullopt)["next_cursor"].is_null());
}

TEST(ProblemTest, CarriesStatusCodeAndOptionalField) {
  json j =
      problem_to_json({422, "invalid_argument", "seed: must be a non-negative integer", "seed"});
  EXPECT_EQ(j["status"], 422);
  EXPECT_EQ(j["code"], "invalid_argument");
  EXPECT_EQ(j["field"], "seed");
  EXPECT_NE(j["type"].get<std::string>().find("invalid_argument"), std::string::npos);
  j = problem_to_json({404, "not_found", "no job x", ""});
  EXPECT_FALSE(j.contains("field"));
  EXPECT_EQ(rfc3339_utc(0), "1970-01-01T00:00:00.000Z");
}

}  // namespace
}  // namespace p3d
