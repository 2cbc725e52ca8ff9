// parse_job_params: the "params" part of a job (fuzzed by tests/fuzz/job_params_fuzzer.cc).

#include <gtest/gtest.h>

#include "proto/error.h"
#include "proto/job.h"

namespace p3d {
namespace {

using nlohmann::json;

std::string refusal(const json& params) {
  try {
    parse_job_params(params);
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    return e.what();
  }
  return "accepted";
}

TEST(JobParamsTest, NormalFormIsAFixedPoint) {
  json landmarks = json::array();
  for (int i = 0; i < 68; ++i) landmarks.push_back({10.5 + i, 20 - i});
  const json params = {{"preset", "fast"},
                       {"seed", 7},
                       {"style_weight", 2.5},
                       {"texture_size", 256},
                       {"content_landmarks", landmarks},
                       {"style_box", {1, 2, 30, 40}},
                       {"portrait_guide_weight", 2.5},
                       {"likeness_floor", 0.75},
                       {"bust", false}};
  const json normal = job_params_to_json(parse_job_params(params));
  // The whole-portrait switches are always in the normal form, the portrait on by default.
  EXPECT_EQ(normal["portrait"], true);
  EXPECT_EQ(normal["portrait_guide_weight"], 2.5);
  EXPECT_EQ(normal["bust"], false);
  EXPECT_EQ(normal["likeness_floor"], 0.75);
  EXPECT_EQ(job_params_to_json(parse_job_params(json::object()))["likeness_floor"], 0.9);
  EXPECT_EQ(normal["preset"], "fast");
  EXPECT_EQ(normal["seed"], 7);
  EXPECT_EQ(normal["content_landmarks"], landmarks);
  EXPECT_EQ(normal["style_box"], json({1, 2, 30, 40}));
  EXPECT_EQ(job_params_to_json(parse_job_params(normal)), normal);
}

TEST(JobParamsTest, RefusalsNameTheField) {
  EXPECT_EQ(refusal({{"style_weight", 11}}), "style_weight: must be in [0.0, 10.0]");
  EXPECT_EQ(refusal({{"texture_size", 300}}), "texture_size: must be a power of two");
  EXPECT_EQ(refusal({{"seed", -1}}), "seed: must be a non-negative integer");
  EXPECT_EQ(refusal({{"content_box", {1, 2, 0, 4}}}), "content_box: must be in [1.0, 100000.0]");
  EXPECT_EQ(refusal({{"style_landmarks", {{1, 2}}}}),
            "style_landmarks: must be an array of 68 [x, y] points");
  EXPECT_EQ(refusal({{"colour", 1}}), "colour: unknown parameter");
  EXPECT_EQ(refusal({{"portrait", 1}}), "portrait: must be true or false");
  EXPECT_EQ(refusal({{"bust", "yes"}}), "bust: must be true or false");
  EXPECT_EQ(refusal({{"portrait_guide_weight", 11}}),
            "portrait_guide_weight: must be in [0.0, 10.0]");
  EXPECT_EQ(refusal({{"likeness_floor", 1.2}}), "likeness_floor: must be in [0.0, 1.0]");
  EXPECT_EQ(refusal(json::array()), "params: must be a JSON object");
}

TEST(JobParamsTest, WebhookAndItsEventsFilter) {
  const json normal = job_params_to_json(
      parse_job_params({{"webhook", "https://hooks.example/p3d?k=1"},
                        {"webhook_events_filter", {"completed", "start", "completed"}}}));
  EXPECT_EQ(normal["webhook"], "https://hooks.example/p3d?k=1");
  EXPECT_EQ(normal["webhook_events_filter"], json({"start", "completed"}));  // ordered, once
  EXPECT_EQ(job_params_to_json(parse_job_params(normal)), normal);
  // Replicate's default: new outputs and the end.
  EXPECT_EQ(job_params_to_json(
                parse_job_params({{"webhook", "http://h.example/"}}))["webhook_events_filter"],
            json({"output", "completed"}));
  EXPECT_FALSE(job_params_to_json(JobParams{}).contains("webhook"));
  EXPECT_EQ(refusal({{"webhook", 5}}), "webhook: must be an http:// or https:// URL");
  EXPECT_EQ(refusal({{"webhook", "file:///etc/passwd"}}),
            "webhook: must be an http:// or https:// URL");
  EXPECT_EQ(refusal({{"webhook", "http://u:p@h.example/"}}),
            "webhook: must not carry a user or password");
  EXPECT_EQ(refusal({{"webhook_events_filter", {"start"}}}),
            "webhook_events_filter: needs a webhook");
  EXPECT_EQ(refusal({{"webhook", "http://h.example/"}, {"webhook_events_filter", {"logs"}}}),
            "webhook_events_filter: must hold only start, output, completed");
  EXPECT_EQ(refusal({{"webhook", "http://h.example/"}, {"webhook_events_filter", json::array()}}),
            "webhook_events_filter: must be a non-empty array of start, output, completed");
}

// Found by fuzz_job_params: {"": 4} was refused as ": unknown parameter", naming no field.
TEST(JobParamsTest, KeysThatCannotNameAFieldAreQuoted) {
  EXPECT_EQ(refusal({{"", 4}}), "params: unknown parameter \"\"");
  EXPECT_EQ(refusal({{"a b\n", 4}}), "params: unknown parameter \"a b\\n\"");
}

}  // namespace
}  // namespace p3d
