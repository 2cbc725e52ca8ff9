#include "proto/job_resource.h"

#include <ctime>
#include <regex>

#include "proto/error.h"

namespace p3d {

using nlohmann::json;

const char* job_state_name(JobState state) {
  switch (state) {
    case JobState::kQueued:
      return "queued";
    case JobState::kRunning:
      return "running";
    case JobState::kSucceeded:
      return "succeeded";
    case JobState::kFailed:
      return "failed";
    case JobState::kCanceled:
      return "canceled";
  }
  return "failed";
}

JobState parse_job_state(const std::string& name, const std::string& field) {
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed,
                     JobState::kCanceled}) {
    if (name == job_state_name(s)) return s;
  }
  throw Error(ErrorCode::kInvalidArgument,
              field + ": must be one of queued, running, succeeded, failed, canceled");
}

bool is_terminal(JobState state) {
  return state == JobState::kSucceeded || state == JobState::kFailed ||
         state == JobState::kCanceled;
}

namespace {
// Namespace scope: workers check names while finishing jobs, and a function-local static,
// built after they start, was destroyed under a finishing worker at exit (found by ASan).
const std::regex kViewName(R"(views/(0|[1-9][0-9]{0,2})\.png)");
}  // namespace

bool is_live_picture_name(const std::string& name) {
  return name == "preview.png" || name == "landmarks_content.png" || name == "landmarks_style.png";
}

bool is_artifact_name(const std::string& name) {
  return name == "model.glb" || name == "texture.png" || name == "texture_content.png" ||
         name == "views.png" || name == "result.json" || name == "landmarks.json" ||
         name == "rig.json" || name == "reenactment.webm" || name == "animation.json" ||
         name == "portrait.png" || name == "portrait.glb" || name == "portrait_views.png" ||
         is_live_picture_name(name) || std::regex_match(name, kViewName);
}

std::string artifact_media_type(const std::string& name) {
  auto ends_with = [&](const std::string& suffix) {
    return name.size() >= suffix.size() &&
           name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (ends_with(".glb")) return "model/gltf-binary";
  if (ends_with(".png")) return "image/png";
  if (ends_with(".json")) return "application/json";
  if (ends_with(".webm")) return "video/webm";
  return "application/octet-stream";
}

std::string sha256_etag(const std::string& sha256_hex) {
  return "\"" + sha256_hex.substr(0, 32) + "\"";
}

std::string artifact_etag(const ArtifactInfo& artifact) {
  return sha256_etag(artifact.sha256);
}

std::string rfc3339_utc(int64_t unix_ms) {
  const std::time_t seconds = std::time_t(unix_ms / 1000);
  std::tm tm{};
  gmtime_r(&seconds, &tm);
  char text[64];
  std::snprintf(text, sizeof(text), "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", tm.tm_year + 1900,
                tm.tm_mon + 1, tm.tm_mday, tm.tm_hour, tm.tm_min, tm.tm_sec, int(unix_ms % 1000));
  return text;
}

std::string job_path(const std::string& id) {
  return "/v1/jobs/" + id;
}

json job_to_json(const JobView& job) {
  const std::string self = job_path(job.id);
  json j = {{"id", job.id},
            {"kind", job.kind},
            {"state", job_state_name(job.state)},
            {"stage", job.stage},
            {"progress", job.progress},
            {"attempts", job.attempts},
            {"cancel_requested", job.cancel_requested},
            {"created_at", rfc3339_utc(job.created_ms)},
            {"params", job.params},
            {"stage_seconds", job.stage_seconds},
            {"links", {{"self", self}, {"events", self + "/events"}}}};
  if (!job.parent.empty()) j["parent"] = job.parent;
  j["queue_position"] = job.queue_position ? json(*job.queue_position) : json(nullptr);
  j["started_at"] = job.started_ms ? json(rfc3339_utc(job.started_ms)) : json(nullptr);
  j["finished_at"] = job.finished_ms ? json(rfc3339_utc(job.finished_ms)) : json(nullptr);
  j["error"] =
      job.error ? json{{"code", job.error->code}, {"message", job.error->message}} : json(nullptr);
  json artifacts = json::array();
  for (const ArtifactInfo& a : job.artifacts) {
    artifacts.push_back({{"name", a.name},
                         {"href", self + "/artifacts/" + a.name},
                         {"media_type", artifact_media_type(a.name)},
                         {"size", a.size},
                         {"etag", artifact_etag(a)}});
  }
  j["artifacts"] = artifacts;
  j["live"] = nullptr;
  if (job.live) {
    // The query string changes the URL exactly when the picture changes, so a browser's cache
    // never shows an old version and fetches an unchanged one once.
    json pictures = json::array();
    for (const LivePicture& picture : job.live->pictures) {
      pictures.push_back({{"name", picture.name},
                          {"href", self + "/artifacts/" + picture.name +
                                       "?v=" + std::to_string(picture.version)}});
    }
    j["live"] = {{"step", job.live->step},
                 {"steps", job.live->steps},
                 {"pictures_written", job.live->pictures_written},
                 {"pictures", pictures}};
  }
  return j;
}

json job_list_to_json(const std::vector<JobView>& jobs,
                      const std::optional<std::string>& next_cursor) {
  json items = json::array();
  for (const JobView& job : jobs) items.push_back(job_to_json(job));
  return {{"jobs", items}, {"next_cursor", next_cursor ? json(*next_cursor) : json(nullptr)}};
}

json problem_to_json(const Problem& problem) {
  json j = {{"type", "https://portrait3d.invalid/problems/" + problem.code},
            {"title", problem.code},
            {"status", problem.status},
            {"code", problem.code},
            {"detail", problem.detail}};
  if (!problem.field.empty()) j["field"] = problem.field;
  return j;
}

}  // namespace p3d
