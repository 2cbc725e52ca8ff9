#pragma once
// Wire form of the service's resources: job states, the job resource, list pages, artifacts and
// problem details (RFC 9457). The server fills these structs; only this file knows the JSON.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "proto/job.h"

namespace p3d {

enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCanceled };

const char* job_state_name(JobState state);  // "queued", "running", ...
// Throws p3d::Error(kInvalidArgument) naming `field` for an unknown name.
JobState parse_job_state(const std::string& name, const std::string& field);
bool is_terminal(JobState state);

struct JobFailure {
  std::string code;  // p3d::error_code_name
  std::string message;
};

struct ArtifactInfo {
  std::string name;    // "model.glb", "views/0.png", ...
  int64_t size = 0;    // bytes
  std::string sha256;  // lowercase hex of the content; the ETag
};

// The artifact names a job may publish: a fixed table plus views/{n}.png. Anything else a job
// writes is never served, so a request path is never joined into a file path unchecked.
bool is_artifact_name(const std::string& name);
// The pictures a running job may show before it ends (JobProgress::pictures): the landmark
// overlays of both images and the frontal preview of the texture. They are artifacts too.
bool is_live_picture_name(const std::string& name);
std::string artifact_media_type(const std::string& name);
// A quoted strong ETag made from a sha256 in hex (its first 128 bits).
std::string sha256_etag(const std::string& sha256_hex);
std::string artifact_etag(const ArtifactInfo& artifact);  // sha256_etag of its sha256

// What a job does: stylize a photo after an artwork, or animate a finished stylization (its
// parent) again by another driving video.
constexpr const char* kStylizeJob = "stylize";
constexpr const char* kAnimationJob = "animation";

struct JobView {
  std::string id;
  std::string kind = kStylizeJob;  // kStylizeJob or kAnimationJob
  std::string parent;              // an animation's animated job; "" for a stylization
  JobState state = JobState::kQueued;
  std::string stage;                      // current or last stage; empty before the first
  int64_t version = 0;                    // grows with every change; the id of its events
  double progress = 0;                    // 0..1
  std::optional<int64_t> queue_position;  // 0 = next to run; only while queued
  int64_t created_ms = 0, started_ms = 0, finished_ms = 0;  // Unix ms; 0 = not yet
  int attempts = 0;
  bool cancel_requested = false;
  nlohmann::json params = nlohmann::json::object();
  nlohmann::json stage_seconds = nlohmann::json::object();
  std::optional<JobFailure> error;
  std::vector<ArtifactInfo> artifacts;
  // While running: the pipeline's latest report (iteration within the stage, pictures so far).
  std::optional<JobProgress> live;
};

std::string job_path(const std::string& id);  // "/v1/jobs/{id}"
nlohmann::json job_to_json(const JobView& job);
nlohmann::json job_list_to_json(const std::vector<JobView>& jobs,
                                const std::optional<std::string>& next_cursor);

// application/problem+json body.
struct Problem {
  int status = 500;
  std::string code;    // stable p3d::error_code_name
  std::string detail;  // human-readable, specific to this occurrence
  std::string field;   // the offending parameter, when one is to blame
};
nlohmann::json problem_to_json(const Problem& problem);

// "2026-01-02T03:04:05.678Z"
std::string rfc3339_utc(int64_t unix_ms);

}  // namespace p3d
