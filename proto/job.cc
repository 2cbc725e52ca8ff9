#include "proto/job.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <set>

#include "proto/error.h"
#include "proto/http_url.h"

namespace p3d {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& field, const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, field + ": " + message);
}

double number_in(const json& j, const std::string& field, double min, double max) {
  if (!j.is_number()) bad(field, "must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v) || v < min || v > max) {
    bad(field, "must be in [" + json(min).dump() + ", " + json(max).dump() + "]");
  }
  return v;
}

double number_in(const json& j, const std::string& field, ParamRange range) {
  return number_in(j, field, range.min, range.max);
}

int int_in(const json& j, const std::string& field, int min, int max) {
  if (!j.is_number_integer()) bad(field, "must be an integer");
  const int64_t v = j.get<int64_t>();
  if (v < min || v > max) {
    bad(field, "must be in [" + std::to_string(min) + ", " + std::to_string(max) + "]");
  }
  return int(v);
}

Landmarks68 landmarks_from(const json& j, const std::string& field) {
  if (!j.is_array() || j.size() != 68) bad(field, "must be an array of 68 [x, y] points");
  Landmarks68 points;
  for (size_t i = 0; i < j.size(); ++i) {
    const std::string at = field + "[" + std::to_string(i) + "]";
    if (!j[i].is_array() || j[i].size() != 2) bad(at, "must be [x, y]");
    points.push_back({number_in(j[i][0], at, -1e5, 1e5), number_in(j[i][1], at, -1e5, 1e5)});
  }
  return points;
}

FaceBox box_from(const json& j, const std::string& field) {
  if (!j.is_array() || j.size() != 4) bad(field, "must be [x, y, width, height]");
  FaceBox box{number_in(j[0], field, -1e5, 1e5), number_in(j[1], field, -1e5, 1e5),
              number_in(j[2], field, 1, 1e5), number_in(j[3], field, 1, 1e5)};
  return box;
}

json landmarks_to_json(const Landmarks68& points) {
  json out = json::array();
  for (const auto& p : points) out.push_back({p[0], p[1]});
  return out;
}

// At namespace scope, not function-local: worker threads parse params, and a function-local
// static built after them would be destroyed before them at exit (ASan saw exactly that).
const std::set<std::string> kKnownParams = {"preset",
                                            "seed",
                                            "style_weight",
                                            "content_weight",
                                            "geometry_scale",
                                            "likeness_floor",
                                            "iterations",
                                            "view_size",
                                            "texture_size",
                                            "content_landmarks",
                                            "style_landmarks",
                                            "content_box",
                                            "style_box",
                                            "webhook",
                                            "webhook_events_filter",
                                            "portrait",
                                            "portrait_guide_weight",
                                            "bust"};

const char* const kPresets[] = {"fast", "default", "high"};

// The filter in kWebhookEvents order without repeats, so the normal form is a fixed point.
std::vector<std::string> events_filter_from(const json& j) {
  const std::string field = "webhook_events_filter";
  if (!j.is_array() || j.empty())
    bad(field, "must be a non-empty array of start, output, completed");
  for (const json& item : j) {
    if (std::find(std::begin(kWebhookEvents), std::end(kWebhookEvents), item) ==
        std::end(kWebhookEvents)) {
      bad(field, "must hold only start, output, completed");
    }
  }
  std::vector<std::string> events;
  for (const char* event : kWebhookEvents) {
    if (std::find(j.begin(), j.end(), event) != j.end()) events.push_back(event);
  }
  return events;
}

json range_control(double value, ParamRange range) {
  return {{"default", value}, {"minimum", range.min}, {"maximum", range.max}};
}

}  // namespace

json job_params_form() {
  const JobParams defaults;
  return {{"preset", {{"default", defaults.preset}, {"choices", kPresets}}},
          {"seed", {{"default", defaults.seed}, {"minimum", 0}}},
          {"style_weight", range_control(defaults.style_weight, kWeightRange)},
          {"content_weight", range_control(defaults.content_weight, kWeightRange)},
          {"geometry_scale", range_control(defaults.geometry_scale, kGeometryScaleRange)},
          {"likeness_floor", range_control(defaults.likeness_floor, kLikenessFloorRange)},
          {"portrait", {{"default", defaults.portrait}, {"choices", {true, false}}}},
          {"portrait_guide_weight", range_control(defaults.portrait_guide_weight, kWeightRange)},
          {"bust", {{"default", defaults.bust}, {"choices", {true, false}}}},
          {"webhook", {{"default", nullptr}, {"format", "uri"}, {"schemes", {"http", "https"}}}},
          {"webhook_events_filter",
           {{"default", defaults.webhook_events_filter}, {"choices", kWebhookEvents}}}};
}

JobParams parse_job_params(const json& j) {
  JobParams p;
  if (j.is_null()) return p;
  if (!j.is_object()) bad("params", "must be a JSON object");
  for (const auto& item : j.items()) {
    const std::string& key = item.key();
    if (kKnownParams.count(key)) continue;
    const bool plain = !key.empty() && key.size() <= 64 &&
                       std::all_of(key.begin(), key.end(),
                                   [](char c) { return std::isalnum(uint8_t(c)) || c == '_'; });
    // A key that cannot name a field is quoted (escaped) in the message instead.
    if (!plain)
      bad("params",
          "unknown parameter " + json(key).dump(-1, ' ', false, json::error_handler_t::replace));
    bad(key, "unknown parameter");
  }
  if (j.contains("preset")) {
    const json& v = j["preset"];
    if (!v.is_string() ||
        std::find(std::begin(kPresets), std::end(kPresets), v) == std::end(kPresets)) {
      bad("preset", "must be one of fast, default, high");
    }
    p.preset = v.get<std::string>();
  }
  if (j.contains("seed")) {
    if (!j["seed"].is_number_unsigned() && !(j["seed"].is_number_integer() && j["seed"] >= 0)) {
      bad("seed", "must be a non-negative integer");
    }
    p.seed = j["seed"].get<uint64_t>();
  }
  if (j.contains("style_weight"))
    p.style_weight = number_in(j["style_weight"], "style_weight", kWeightRange);
  if (j.contains("content_weight")) {
    p.content_weight = number_in(j["content_weight"], "content_weight", kWeightRange);
  }
  if (j.contains("geometry_scale")) {
    p.geometry_scale = number_in(j["geometry_scale"], "geometry_scale", kGeometryScaleRange);
  }
  if (j.contains("likeness_floor")) {
    p.likeness_floor = number_in(j["likeness_floor"], "likeness_floor", kLikenessFloorRange);
  }
  if (j.contains("portrait")) {
    if (!j["portrait"].is_boolean()) bad("portrait", "must be true or false");
    p.portrait = j["portrait"].get<bool>();
  }
  if (j.contains("bust")) {
    if (!j["bust"].is_boolean()) bad("bust", "must be true or false");
    p.bust = j["bust"].get<bool>();
  }
  if (j.contains("portrait_guide_weight")) {
    p.portrait_guide_weight =
        number_in(j["portrait_guide_weight"], "portrait_guide_weight", kWeightRange);
  }
  if (j.contains("iterations")) p.iterations = int_in(j["iterations"], "iterations", 1, 5000);
  if (j.contains("view_size")) p.view_size = int_in(j["view_size"], "view_size", 64, 1024);
  if (j.contains("texture_size")) {
    p.texture_size = int_in(j["texture_size"], "texture_size", 128, 4096);
    if (p.texture_size & (p.texture_size - 1)) bad("texture_size", "must be a power of two");
  }
  if (j.contains("content_landmarks")) {
    p.content_landmarks = landmarks_from(j["content_landmarks"], "content_landmarks");
  }
  if (j.contains("style_landmarks")) {
    p.style_landmarks = landmarks_from(j["style_landmarks"], "style_landmarks");
  }
  if (j.contains("content_box")) p.content_box = box_from(j["content_box"], "content_box");
  if (j.contains("style_box")) p.style_box = box_from(j["style_box"], "style_box");
  if (j.contains("webhook")) {
    if (!j["webhook"].is_string()) bad("webhook", "must be an http:// or https:// URL");
    p.webhook = j["webhook"].get<std::string>();
    parse_http_url(p.webhook, "webhook");
  }
  if (j.contains("webhook_events_filter")) {
    if (p.webhook.empty()) bad("webhook_events_filter", "needs a webhook");
    p.webhook_events_filter = events_filter_from(j["webhook_events_filter"]);
  }
  return p;
}

json job_params_to_json(const JobParams& p) {
  json j = {{"preset", p.preset},
            {"seed", p.seed},
            {"style_weight", p.style_weight},
            {"content_weight", p.content_weight},
            {"geometry_scale", p.geometry_scale},
            {"likeness_floor", p.likeness_floor},
            {"portrait", p.portrait},
            {"portrait_guide_weight", p.portrait_guide_weight},
            {"bust", p.bust}};
  if (p.iterations) j["iterations"] = p.iterations;
  if (p.view_size) j["view_size"] = p.view_size;
  if (p.texture_size) j["texture_size"] = p.texture_size;
  if (p.content_landmarks) j["content_landmarks"] = landmarks_to_json(*p.content_landmarks);
  if (p.style_landmarks) j["style_landmarks"] = landmarks_to_json(*p.style_landmarks);
  if (p.content_box) {
    j["content_box"] = {p.content_box->x, p.content_box->y, p.content_box->width,
                        p.content_box->height};
  }
  if (p.style_box) {
    j["style_box"] = {p.style_box->x, p.style_box->y, p.style_box->width, p.style_box->height};
  }
  if (!p.webhook.empty()) {
    j["webhook"] = p.webhook;
    j["webhook_events_filter"] = p.webhook_events_filter;
  }
  return j;
}

json job_progress_to_json(const JobProgress& p) {
  json pictures = json::array();
  for (const LivePicture& picture : p.pictures) {
    pictures.push_back({{"name", picture.name}, {"version", picture.version}});
  }
  return {{"stage", p.stage},     {"step", p.step},
          {"steps", p.steps},     {"fraction", p.fraction},
          {"pictures", pictures}, {"pictures_written", p.pictures_written}};
}

JobProgress job_progress_from_json(const json& j) {
  JobProgress p;
  p.stage = j.value("stage", "");
  p.step = j.value("step", 0);
  p.steps = j.value("steps", 0);
  p.fraction = j.value("fraction", 0.0);
  for (const json& picture : j.value("pictures", json::array())) {
    if (picture.is_object()) {
      p.pictures.push_back({picture.value("name", ""), picture.value("version", 0)});
    }
  }
  p.pictures_written = j.value("pictures_written", 0);
  return p;
}

}  // namespace p3d
