#include "server/http_api.h"

#include <httplib.h>

#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <regex>
#include <sstream>

#include "pipeline/core/assets.h"
#include "pipeline/core/image_io.h"
#include "pipeline/core/sha256.h"
#include "pipeline/core/video_io.h"
#include "proto/ascii.h"
#include "proto/error.h"
#include "proto/http_url.h"
#include "proto/job.h"
#include "server/json_log.h"
#include "server/multipart_form.h"
#include "server/problem.h"
#include "server/web_app.h"
#include "server/webhooks/webhook_destination.h"

namespace p3d::server {
namespace {

using httplib::Request;
using httplib::Response;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

constexpr const char* kJobId = "([0-9a-f]{32})";
constexpr const char* kJson = "application/json";

thread_local Clock::time_point request_started;

// Routes that need no API key: health checks, the web app's files (a browser sends no key
// when it loads a page) and the limits a page needs to know before it has a key.
bool is_public_route(const std::string& path) {
  return path == "/healthz" || path == "/readyz" || path == "/v1/limits" || is_web_path(path);
}

std::string bearer_token(const Request& req) {
  const std::string header = req.get_header_value("Authorization");
  const std::string prefix = "Bearer ";
  if (header.size() <= prefix.size() || header.compare(0, prefix.size(), prefix) != 0) return "";
  return header.substr(prefix.size());
}

// Compares in time independent of where the strings differ.
bool same_key(const std::string& a, const std::string& b) {
  unsigned diff = unsigned(a.size() != b.size());
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) diff |= uint8_t(a[i] ^ b[i]);
  return diff == 0;
}

// The owner of a request's jobs: a hash of its API key (keys are never stored), or nullopt
// when keys are off and every job is visible to every caller.
std::optional<std::string> owner_of(const ApiContext& ctx, const Request& req) {
  if (ctx.config.api_keys.empty()) return std::nullopt;
  return core::sha256_hex(bearer_token(req)).substr(0, 32);
}

bool origin_allowed(const ApiContext& ctx, const std::string& origin) {
  const auto& allowed = ctx.config.cors_origins;
  return !origin.empty() && (std::find(allowed.begin(), allowed.end(), "*") != allowed.end() ||
                             std::find(allowed.begin(), allowed.end(), origin) != allowed.end());
}

// httplib applies a request's Range to any body it sends, problems included, which left a
// client with a cut JSON document under a 404. Problems are always sent whole: the Request is
// httplib's own mutable object, handed to handlers as const.
void send_whole_problem(const Request& req, Response& res, const Error& error, int status = 0) {
  const_cast<Request&>(req).ranges.clear();
  send_problem(res, error, status);
}

void send_json(Response& res, int status, const json& body) {
  res.status = status;
  res.set_content(body.dump(-1, ' ', false, json::error_handler_t::replace), kJson);
}

std::string image_extension(core::ImageType type) {
  return type == core::ImageType::kJpeg ? "jpg" : core::image_type_name(type);
}

Error body_too_large(const ApiContext& ctx) {
  return Error(ErrorCode::kPayloadTooLarge, "the request body is over the limit of " +
                                                std::to_string(max_request_bytes(ctx.config)) +
                                                " bytes");
}

// Makes httplib hand a multipart body over as it is, for MultipartForm: it runs its own
// multipart parser whenever the request's Content-Type says multipart/form-data. The header is
// put back when this ends. The Request is httplib's own mutable object, handed over as const.
class RawBodyReading {
 public:
  explicit RawBodyReading(const Request& req) {
    if (!req.is_multipart_form_data()) return;
    header_ = &const_cast<Request&>(req).headers.find("Content-Type")->second;
    original_ = *header_;
    *header_ = "application/octet-stream";
  }
  ~RawBodyReading() {
    if (header_) *header_ = original_;
  }
  RawBodyReading(const RawBodyReading&) = delete;
  RawBodyReading& operator=(const RawBodyReading&) = delete;

 private:
  std::string* header_ = nullptr;
  std::string original_;
};

// The body of an upload route, read whole and parsed; refused unless it is multipart/form-data
// with only the parts `parts` (`described` names them for a person).
MultipartForm read_form(const ApiContext& ctx, const Request& req, Response& res,
                        const httplib::ContentReader& reader, const std::vector<std::string>& parts,
                        const std::string& described) {
  const int64_t limit = max_request_bytes(ctx.config);
  std::string body;
  bool over_limit = false;  // httplib checks a Content-Length; a chunked body is checked here
  bool whole = false;
  // Reserved up front: growing by doubling held up to twice the body at its last copy.
  const int64_t announced =
      std::strtoll(req.get_header_value("Content-Length").c_str(), nullptr, 10);
  if (announced > 0 && announced <= limit) body.reserve(size_t(announced));
  {
    const RawBodyReading raw(req);
    whole = reader([&](const char* data, size_t size) {
      over_limit = int64_t(body.size() + size) > limit;
      if (!over_limit) body.append(data, size);
      return !over_limit;
    });
  }
  if (over_limit || res.status == 413) throw body_too_large(ctx);
  if (!whole) throw Error(ErrorCode::kBadRequest, "the request body could not be read whole");
  const std::string content_type = req.get_header_value("Content-Type");
  if (!MultipartForm::is_form_data(content_type)) {
    throw Error(ErrorCode::kUnsupportedMediaType,
                "the body must be multipart/form-data with " + described);
  }
  MultipartForm form = MultipartForm::parse(content_type, body);
  for (const FormPart& part : form.parts()) {
    if (std::find(parts.begin(), parts.end(), part.name) == parts.end()) {
      throw Error(ErrorCode::kInvalidArgument, part.name + ": unknown form part");
    }
    if (form.find(part.name) != &part) {
      throw Error(ErrorCode::kInvalidArgument, part.name + ": given more than once");
    }
  }
  return form;
}

// The part's bytes are moved out of `form`, not copied: a body may hold 100 MB.
UploadedFile read_image(const ApiContext& ctx, MultipartForm& form, const std::string& part) {
  FormPart* found = form.find(part);
  if (!found) {
    throw Error(ErrorCode::kInvalidArgument, part + ": missing (a JPEG, PNG or WebP file)");
  }
  std::string bytes = std::move(found->content);
  if (int64_t(bytes.size()) > ctx.config.max_upload_bytes) {
    throw Error(ErrorCode::kPayloadTooLarge, part + ": " + std::to_string(bytes.size()) +
                                                 " bytes; the limit is " +
                                                 std::to_string(ctx.config.max_upload_bytes));
  }
  try {
    // Sniffs the type, checks the header's pixel count, then decodes to prove it is whole.
    core::decode_image(bytes, part + " image", upload_image_limits(ctx.config));
  } catch (const Error& e) {
    throw Error(e.code(), part + ": " + e.what());
  }
  const std::string extension = image_extension(core::sniff_image_type(bytes));
  return {std::move(bytes), extension};
}

// A copy of upload bytes in a temporary file, removed with this object: the video decoder
// reads a file.
class TempFile {
 public:
  explicit TempFile(const std::string& bytes) {
    std::string name = (std::filesystem::temp_directory_path() / "p3d-upload-XXXXXX").string();
    const int fd = mkstemp(name.data());
    if (fd < 0) throw Error(ErrorCode::kInternal, "cannot create a temporary file for an upload");
    path_ = name;
    size_t written = 0;
    while (written < bytes.size()) {
      const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
      if (n <= 0) break;
      written += size_t(n);
    }
    ::close(fd);
    if (written != bytes.size()) {
      throw Error(ErrorCode::kInternal, "cannot write a temporary file for an upload");
    }
  }
  ~TempFile() {
    std::error_code ignored;
    std::filesystem::remove(path_, ignored);
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The driving video part, checked as images are: its size, then a whole decode under the
// video limits, so a video that is not one, is damaged or is too long is refused here (422 /
// 413 naming the part) instead of failing its job later. Whether a face is in it only the job
// finds out. Frames are decoded small (the check needs none of their pixels) in a child
// process, so a hostile file cannot hang or crash the server.
std::optional<UploadedFile> read_video(const ApiContext& ctx, MultipartForm& form, bool required) {
  const std::string part = "driving";
  FormPart* found = form.find(part);
  if (!found) {
    if (required)
      throw Error(ErrorCode::kInvalidArgument, part + ": missing (an MP4, MOV or WebM video)");
    return std::nullopt;
  }
  std::string bytes = std::move(found->content);
  const VideoLimits& limits = ctx.config.video;
  if (int64_t(bytes.size()) > limits.max_bytes) {
    throw Error(ErrorCode::kVideoTooLarge, part + ": " + std::to_string(bytes.size()) +
                                               " bytes; the limit is " +
                                               std::to_string(limits.max_bytes));
  }
  const core::VideoType type = core::sniff_video_type(bytes);
  try {
    const TempFile file(bytes);
    core::VideoDecodeOptions options;
    options.max_side = 64;
    // The check holds an HTTP thread, so a decoder that runs this long on an upload is stopped
    // and the video refused (a hostile file kept the fuzzer's request 60 s in the decoder).
    options.timeout_seconds = 10;
    core::read_video_file(file.path(), "video", limits, options);
  } catch (const Error& e) {
    throw Error(e.code(), part + ": " + e.what());
  }
  return UploadedFile{std::move(bytes), type == core::VideoType::kMatroska ? "webm" : "mp4"};
}

// A webhook this server will call: it can sign the calls, and the host is not internal
// (webhook_destination.h).
void check_webhook(const ApiContext& ctx, const std::string& webhook) {
  if (ctx.config.webhook_secrets.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                "webhook: this server has no secret to sign webhook calls with (--webhook-secret)");
  }
  try {
    webhook_address(parse_http_url(webhook, "webhook"), ctx.config.webhook_allow_hosts, "webhook");
  } catch (const Error& e) {
    throw Error(ErrorCode::kInvalidArgument, e.what());  // a host that does not resolve, too
  }
}

json read_params(const ApiContext& ctx, const MultipartForm& form) {
  const FormPart* found = form.find("params");
  if (!found) return job_params_to_json(JobParams{});
  const json j = json::parse(found->content, nullptr, false);
  if (j.is_discarded()) throw Error(ErrorCode::kInvalidArgument, "params: not valid JSON");
  const JobParams params = parse_job_params(j);
  if (!params.webhook.empty()) check_webhook(ctx, params.webhook);
  return job_params_to_json(params);
}

// The seconds of a `Prefer: wait=N` (RFC 7240), at most kMaxWaitSeconds; nullopt without one.
// Preferences are hints: a malformed one is ignored, as the RFC asks.
constexpr int kMaxWaitSeconds = 60;
std::optional<int> preferred_wait(const Request& req) {
  for (size_t i = 0; i < req.get_header_value_count("Prefer"); ++i) {
    std::stringstream in(req.get_header_value("Prefer", i));
    std::string item;
    while (std::getline(in, item, ',')) {
      item = item.substr(0, item.find(';'));  // preference parameters do not matter here
      item.erase(std::remove_if(item.begin(), item.end(), [](char c) { return c == ' '; }),
                 item.end());
      item = ascii_lower(item);
      if (item.rfind("wait=", 0) != 0) continue;
      std::string value = item.substr(5);
      if (value.size() >= 2 && value.front() == '"' && value.back() == '"') {
        value = value.substr(1, value.size() - 2);
      }
      if (value.empty() || value.size() > 9 || !std::all_of(value.begin(), value.end(), [](char c) {
            return std::isdigit(uint8_t(c));
          })) {
        continue;
      }
      return std::min(std::stoi(value), kMaxWaitSeconds);
    }
  }
  return std::nullopt;
}

// The job once it has ended, or as it is when `seconds` have passed or the server stops.
JobView wait_for_end(ApiContext& ctx, JobView job, const std::optional<std::string>& owner,
                     int seconds) {
  const auto deadline = Clock::now() + std::chrono::seconds(seconds);
  uint64_t seen = ctx.runner.change_count();  // before the read, so no change is missed
  for (;;) {
    const std::optional<JobView> now = ctx.runner.view(job.id, owner);
    if (!now) return job;  // deleted meanwhile: the job as it was accepted
    job = *now;
    const auto left = deadline - Clock::now();
    if (is_terminal(job.state) || ctx.runner.stopping() || left <= Clock::duration::zero()) {
      return job;
    }
    seen = ctx.runner.wait_for_change(
        seen,
        std::chrono::duration_cast<std::chrono::milliseconds>(left) + std::chrono::milliseconds(1));
  }
}

std::string idempotency_key(const Request& req) {
  if (!req.has_header("Idempotency-Key")) return "";
  const std::string key = req.get_header_value("Idempotency-Key");
  const bool printable =
      std::all_of(key.begin(), key.end(), [](char c) { return c > 32 && c < 127; });
  if (key.empty() || key.size() > 255 || !printable) {
    throw Error(ErrorCode::kInvalidArgument,
                "Idempotency-Key: must be 1 to 255 printable ASCII characters");
  }
  return key;
}

int query_int(const Request& req, const std::string& name, int fallback, int min, int max) {
  if (!req.has_param(name.c_str())) return fallback;
  const std::string text = req.get_param_value(name.c_str());
  const bool digits =
      !text.empty() && text.size() < 10 &&
      std::all_of(text.begin(), text.end(), [](char c) { return std::isdigit(uint8_t(c)); });
  const int v = digits ? std::stoi(text) : -1;
  if (v < min || v > max) {
    throw Error(ErrorCode::kInvalidArgument, name + ": must be an integer in [" +
                                                 std::to_string(min) + ", " + std::to_string(max) +
                                                 "]");
  }
  return v;
}

int64_t parse_cursor(const Request& req) {
  if (!req.has_param("cursor")) return 0;
  const std::string text = req.get_param_value("cursor");
  const bool digits =
      !text.empty() && text.size() < 19 &&
      std::all_of(text.begin(), text.end(), [](char c) { return std::isdigit(uint8_t(c)); });
  if (!digits || std::stoll(text) <= 0) {
    throw Error(ErrorCode::kInvalidArgument, "cursor: not a cursor from a previous page");
  }
  return std::stoll(text);
}

bool etag_matches(const std::string& if_none_match, const std::string& etag) {
  std::stringstream in(if_none_match);
  std::string item;
  while (std::getline(in, item, ',')) {
    item.erase(0, item.find_first_not_of(' '));
    item.erase(item.find_last_not_of(' ') + 1);
    if (item.rfind("W/", 0) == 0) item.erase(0, 2);
    if (item == "*" || item == etag) return true;
  }
  return false;
}

Error not_found(const std::string& id) {
  return Error(ErrorCode::kNotFound, "no job " + id);
}

// --- handlers ---------------------------------------------------------------------------------

// The answer to an accepted submission: 202 with the job and its Location, or (Prefer: wait=N)
// 201 with the job once it has ended within N seconds.
void send_accepted(ApiContext& ctx, const Request& req, Response& res, JobView job, bool created) {
  res.set_header("Location", job_path(job.id));
  if (!created) res.set_header("Idempotent-Replayed", "true");
  // Prefer: wait=N holds this HTTP thread; at most half of them wait, so polls still get
  // through. Beyond that the preference is not applied and the answer comes at once.
  int status = 202;
  if (const std::optional<int> wait = preferred_wait(req)) {
    if (ctx.waiting_submissions.fetch_add(1) < std::max(1, ctx.config.http_threads / 2)) {
      job = wait_for_end(ctx, job, owner_of(ctx, req), *wait);
      res.set_header("Preference-Applied", "wait=" + std::to_string(*wait));
      if (is_terminal(job.state)) status = 201;
    }
    ctx.waiting_submissions.fetch_sub(1);
  }
  send_json(res, status, job_to_json(job));
}

void post_job(ApiContext& ctx, const Request& req, Response& res,
              const httplib::ContentReader& reader) {
  MultipartForm form = read_form(ctx, req, res, reader, {"content", "style", "params", "driving"},
                                 "parts content, style, params and (optionally) driving");
  Submission s;
  s.owner = owner_of(ctx, req).value_or("");
  s.idempotency_key = idempotency_key(req);
  s.params = read_params(ctx, form);
  s.content = read_image(ctx, form, "content");
  s.style = read_image(ctx, form, "style");
  s.driving = read_video(ctx, form, false);
  auto [job, created] = ctx.runner.submit(std::move(s));
  send_accepted(ctx, req, res, std::move(job), created);
}

// A succeeded stylization animated again by another driving video, without its texture stage.
void post_animation(ApiContext& ctx, const Request& req, Response& res,
                    const httplib::ContentReader& reader) {
  MultipartForm form = read_form(ctx, req, res, reader, {"driving"}, "the part driving");
  Submission s;
  s.owner = owner_of(ctx, req).value_or("");
  s.idempotency_key = idempotency_key(req);
  s.driving = read_video(ctx, form, true);
  auto [job, created] = ctx.runner.animate(req.matches[1], owner_of(ctx, req), std::move(s));
  send_accepted(ctx, req, res, std::move(job), created);
}

void get_job(ApiContext& ctx, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  const auto job = ctx.runner.view(id, owner_of(ctx, req));
  if (!job) throw not_found(id);
  send_json(res, 200, job_to_json(*job));
}

void list_jobs(ApiContext& ctx, const Request& req, Response& res) {
  std::optional<JobState> state;
  if (req.has_param("state")) state = parse_job_state(req.get_param_value("state"), "state");
  const int limit = query_int(req, "limit", 20, 1, 100);
  int64_t last_seq = 0;
  const auto jobs = ctx.runner.list(owner_of(ctx, req), state, limit, parse_cursor(req), &last_seq);
  std::optional<std::string> next;
  if (int(jobs.size()) == limit) next = std::to_string(last_seq);
  send_json(res, 200, job_list_to_json(jobs, next));
}

void delete_job(ApiContext& ctx, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  const auto owner = owner_of(ctx, req);
  const CancelOutcome outcome = ctx.runner.cancel(id, owner);
  switch (outcome) {
    case CancelOutcome::kNotFound:
      throw not_found(id);
    case CancelOutcome::kDeleted:
      res.status = 204;
      return;
    case CancelOutcome::kCanceled:
    case CancelOutcome::kCancelRequested: {
      // The status says what this request did; the body is the job as it is now, which for a
      // running job may already be canceled (its worker saw the flag before this read).
      const int status = outcome == CancelOutcome::kCanceled ? 200 : 202;
      const auto job = ctx.runner.view(id, owner);
      if (!job) throw not_found(id);
      send_json(res, status, job_to_json(*job));
      return;
    }
  }
}

// A picture of a job that is still running (JobProgress::pictures). It changes as the job
// goes, so its ETag is of the bytes read and a cache must revalidate it.
bool send_live_picture(ApiContext& ctx, const Request& req, Response& res) {
  const std::string id = req.matches[1], name = req.matches[2];
  std::optional<std::string> bytes = ctx.runner.live_picture(id, owner_of(ctx, req), name);
  if (!bytes) return false;  // not running (any more): the picture may be an artifact
  const std::string etag = sha256_etag(core::sha256_hex(*bytes));
  res.set_header("ETag", etag);
  res.set_header("Cache-Control", "private, no-cache");
  if (etag_matches(req.get_header_value("If-None-Match"), etag)) {
    res.status = 304;
    return true;
  }
  res.status = req.ranges.empty() ? 200 : 206;
  res.set_content(std::move(*bytes), artifact_media_type(name));
  return true;
}

void get_artifact(ApiContext& ctx, const Request& req, Response& res) {
  const std::string id = req.matches[1], name = req.matches[2];
  if (is_live_picture_name(name) && send_live_picture(ctx, req, res)) return;
  const auto found = ctx.runner.artifact(id, owner_of(ctx, req), name);
  if (!found) {
    throw Error(ErrorCode::kNotFound, "job " + id + " has no artifact '" + name +
                                          "' (artifacts exist once a job has succeeded)");
  }
  const std::string etag = artifact_etag(*found);
  res.set_header("ETag", etag);
  res.set_header("Cache-Control", "private, max-age=3600");
  if (etag_matches(req.get_header_value("If-None-Match"), etag)) {
    res.status = 304;
    return;
  }
  // Streamed from the store a piece at a time (httplib asks for the requested range only).
  // An empty read first: a file gone since the lookup is a 404, not a cut-off 200.
  const ArtifactInfo artifact = *found;
  ctx.runner.read_artifact(id, artifact, 0, 0, [](const char*, size_t) { return true; });
  res.status = req.ranges.empty() ? 200 : 206;
  res.set_content_provider(
      size_t(artifact.size), artifact_media_type(name),
      [&ctx, id, artifact](size_t offset, size_t length, httplib::DataSink& sink) {
        try {
          ctx.runner.read_artifact(
              id, artifact, int64_t(offset), int64_t(length),
              [&sink](const char* data, size_t size) { return sink.write(data, size); });
        } catch (const std::exception& e) {  // deleted or expired since the lookup
          spdlog::warn("artifact {} of {} could not be read: {}", artifact.name, id, e.what());
          return false;
        }
        return true;
      });
}

// What a client sees of a job: the stream writes an event when it changes.
std::string change_key(const JobView& job) {
  std::ostringstream key;
  key << job_state_name(job.state) << '.' << job.stage << '.' << int(job.progress * 1000) << '.'
      << (job.live ? job.live->pictures_written : 0);
  return key.str();
}

// Server-Sent Events: the job resource on every change of state, stage, progress or pictures.
void job_events(ApiContext& ctx, const Request& req, Response& res) {
  const std::string id = req.matches[1];
  const auto owner = owner_of(ctx, req);
  if (!ctx.runner.view(id, owner)) throw not_found(id);
  if (ctx.event_streams.fetch_add(1) >= ctx.config.max_event_streams) {
    ctx.event_streams.fetch_sub(1);
    throw Error(ErrorCode::kUnavailable, "too many open event streams; poll the job instead");
  }
  struct Stream {
    uint64_t seen = 0;
    bool started = false;
    std::string last_key, last_state;
    Clock::time_point last_write;
    int64_t resume_after = -1;  // Last-Event-ID of a reconnecting client
  };
  auto stream = std::make_shared<Stream>();
  const std::string last_event_id = req.get_header_value("Last-Event-ID");
  if (!last_event_id.empty() && last_event_id.size() < 19 &&
      last_event_id.find_first_not_of("0123456789") == std::string::npos) {
    stream->resume_after = std::stoll(last_event_id);
  }
  res.set_header("Cache-Control", "no-cache");
  res.set_chunked_content_provider(
      "text/event-stream",
      [&ctx, id, owner, stream](size_t, httplib::DataSink& sink) {
        if (stream->started) {
          stream->seen = ctx.runner.wait_for_change(stream->seen, std::chrono::seconds(1));
        } else {
          stream->seen = ctx.runner.change_count();
          stream->started = true;
        }
        const auto job = ctx.runner.view(id, owner);
        if (!job) {
          sink.done();
          return true;
        }
        const std::string key = change_key(*job);
        std::string chunk;
        if (stream->resume_after >= 0) {
          if (job->version <= stream->resume_after) {
            // The client has this one already (it reconnected, maybe to another replica).
            stream->last_key = key;
            stream->last_state = job_state_name(job->state);
          }
          stream->resume_after = -1;
        }
        if (key != stream->last_key) {
          const bool state_changed = stream->last_state != job_state_name(job->state);
          chunk = std::string("event: ") + (state_changed ? "state" : "progress") +
                  "\nid: " + std::to_string(job->version) + "\ndata: " + job_to_json(*job).dump() +
                  "\n\n";
          stream->last_key = key;
          stream->last_state = job_state_name(job->state);
        } else if (Clock::now() - stream->last_write >= std::chrono::seconds(2)) {
          // Keeps proxies from closing an idle stream, and a write is how a client that has
          // gone is noticed: its slot of --max-event-streams comes free within seconds.
          chunk = ": keep-alive\n\n";
        }
        if (!chunk.empty()) {
          if (!sink.write(chunk.data(), chunk.size())) return false;
          stream->last_write = Clock::now();
        }
        if (is_terminal(job->state) || ctx.runner.stopping()) sink.done();
        return true;
      },
      [&ctx](bool) { ctx.event_streams.fetch_sub(1); });
}

// What a client needs to build a submission form: whether a key is needed, the upload limits
// every image and driving video is checked against, and each parameter's default and range.
void get_limits(ApiContext& ctx, Response& res) {
  send_json(res, 200,
            {{"api_key_required", !ctx.config.api_keys.empty()},
             {"upload",
              {{"max_bytes", ctx.config.max_upload_bytes},
               {"max_pixels", ctx.config.max_pixels},
               {"min_side", ctx.config.min_image_side},
               {"media_types", {"image/jpeg", "image/png", "image/webp"}}}},
             {"video",
              {{"max_bytes", ctx.config.video.max_bytes},
               {"max_seconds", ctx.config.video.max_seconds},
               {"max_frames", ctx.config.video.max_frames},
               {"max_pixels", ctx.config.video.max_pixels},
               {"media_types", {"video/mp4", "video/quicktime", "video/webm"}}}},
             {"params", job_params_form()}});
}

// A file of the web app, or the problem an unknown route gets.
void get_web_file(const WebApp& app, const Request& req, Response& res) {
  const WebFile* file = app.find(req.path);
  if (!file) {
    throw Error(ErrorCode::kNotFound,
                app.empty() && req.path == "/"
                    ? "the web app is not installed (the build puts it in web/ beside the "
                      "executable; --web-dir names another folder)"
                    : "no route " + req.method + " " + req.path);
  }
  res.set_header("ETag", file->etag);
  res.set_header("Cache-Control", file->cache_control);
  res.set_header("Content-Security-Policy", kWebContentSecurityPolicy);
  res.set_header("X-Content-Type-Options", "nosniff");
  res.set_header("Referrer-Policy", "no-referrer");
  if (etag_matches(req.get_header_value("If-None-Match"), file->etag)) {
    res.status = 304;
    return;
  }
  const_cast<Request&>(req).ranges.clear();  // the app's files are always sent whole
  res.status = 200;
  res.set_content(file->body, file->media_type);
}

void readyz(ApiContext& ctx, Response& res) {
  try {
    ctx.readiness();
    ctx.store.check_writable();
  } catch (const std::exception& e) {
    throw Error(ErrorCode::kUnavailable, std::string("not ready: ") + e.what());
  }
  if (ctx.runner.stopping()) throw Error(ErrorCode::kUnavailable, "shutting down");
  send_json(res, 200, {{"status", "ready"}});
}

void metrics(ApiContext& ctx, Response& res) {
  res.set_content(ctx.metrics.render(ctx.store.count_by_state(), ctx.runner.queue_depth(),
                                     ctx.runner.busy_workers()),
                  "text/plain; version=0.0.4; charset=utf-8");
}

// --- cross-cutting ----------------------------------------------------------------------------

httplib::Server::HandlerResponse before_routing(ApiContext& ctx, const Request& req,
                                                Response& res) {
  request_started = Clock::now();
  const std::string origin = req.get_header_value("Origin");
  if (origin_allowed(ctx, origin)) {
    res.set_header("Access-Control-Allow-Origin", origin);
    res.set_header("Vary", "Origin");
    res.set_header("Access-Control-Expose-Headers",
                   "Location, ETag, Retry-After, Preference-Applied");
  }
  if (req.method == "OPTIONS") {  // CORS preflight; browsers send no credentials with it
    if (origin_allowed(ctx, origin)) {
      res.set_header("Access-Control-Allow-Methods", "GET, POST, DELETE, OPTIONS");
      res.set_header("Access-Control-Allow-Headers",
                     "Authorization, Content-Type, Idempotency-Key, If-None-Match, Prefer");
      res.set_header("Access-Control-Max-Age", "600");
    }
    res.status = 204;
    return httplib::Server::HandlerResponse::Handled;
  }
  if (!ctx.config.api_keys.empty() && !is_public_route(req.path)) {
    const std::string token = bearer_token(req);
    bool known = false;
    for (const std::string& key : ctx.config.api_keys) known |= same_key(token, key);
    if (!known) {
      res.set_header("WWW-Authenticate", "Bearer");
      send_whole_problem(req, res,
                         Error(ErrorCode::kUnauthenticated,
                               token.empty() ? "an API key is required (Authorization: Bearer KEY)"
                                             : "the API key is not valid"));
      return httplib::Server::HandlerResponse::Handled;
    }
  }
  return httplib::Server::HandlerResponse::Unhandled;
}

void on_exception(ApiContext& ctx, const Request& req, Response& res, std::exception_ptr ep) {
  try {
    std::rethrow_exception(ep);
  } catch (const Error& e) {
    if (e.code() == ErrorCode::kQueueFull) {
      res.set_header("Retry-After", std::to_string(ctx.runner.retry_after_seconds()));
    }
    if (e.code() == ErrorCode::kInternal) spdlog::error("request failed: {}", e.what());
    send_whole_problem(req, res, e);
  } catch (const std::exception& e) {
    spdlog::error("request failed: {}", e.what());
    send_whole_problem(req, res, Error(ErrorCode::kInternal, "internal error"));
  }
}

// Errors httplib answers itself (no route, body over the limit) get a problem body too.
httplib::Server::HandlerResponse on_error(const ApiContext& ctx, const Request& req,
                                          Response& res) {
  if (!res.body.empty() || res.status < 400) return httplib::Server::HandlerResponse::Unhandled;
  const ErrorCode code = error_code_for_status(res.status);
  std::string detail = "no route " + req.method + " " + req.path;
  if (code == ErrorCode::kPayloadTooLarge) {
    detail = body_too_large(ctx).what();
  } else if (res.status == 400) {
    detail = "the HTTP request is malformed: its request line or headers could not be parsed";
  } else if (code != ErrorCode::kNotFound) {
    detail = "the request could not be handled (HTTP " + std::to_string(res.status) + ")";
  }
  send_whole_problem(req, res, Error(code, detail), res.status);
  return httplib::Server::HandlerResponse::Handled;
}

void log_request(ApiContext& ctx, const Request& req, const Response& res) {
  ctx.metrics.count_request(route_of(req.path), req.method, res.status);
  static const std::regex job_path_re(R"(/v1/jobs/([0-9a-f]{32}).*)");
  std::smatch m;
  std::optional<LogJobScope> scope;
  if (std::regex_match(req.path, m, job_path_re)) scope.emplace(m[1].str());
  const double ms =
      std::chrono::duration<double, std::milli>(Clock::now() - request_started).count();
  // Polling GETs are frequent; keep them out of the info log.
  const auto level = res.status >= 500     ? spdlog::level::err
                     : res.status >= 400   ? spdlog::level::warn
                     : req.method == "GET" ? spdlog::level::debug
                                           : spdlog::level::info;
  log_fields(level, "http request",
             {{"method", req.method},
              {"path", req.path},
              {"status", res.status},
              {"ms", std::round(ms * 10) / 10},
              {"remote", req.remote_addr}});
}

}  // namespace

void register_routes(httplib::Server& http, ApiContext& ctx, Routes routes) {
  auto route = [&ctx](void (*handler)(ApiContext&, const Request&, Response&)) {
    return [&ctx, handler](const Request& req, Response& res) { handler(ctx, req, res); };
  };
  // Upload routes read their body themselves (read_form).
  auto upload = [&ctx](void (*handler)(ApiContext&, const Request&, Response&,
                                       const httplib::ContentReader&)) {
    return
        [&ctx, handler](const Request& req, Response& res, const httplib::ContentReader& reader) {
          handler(ctx, req, res, reader);
        };
  };
  if (routes == Routes::kApi) {
    const std::string job = std::string("/v1/jobs/") + kJobId;
    http.Post("/v1/jobs", upload(post_job));
    http.Get("/v1/jobs", route(list_jobs));
    http.Post(job + "/animations", upload(post_animation));
    http.Get(job, route(get_job));
    http.Delete(job, route(delete_job));
    http.Get(job + "/events", route(job_events));
    http.Get(job + "/artifacts/(.+)", route(get_artifact));
    http.Get("/v1/limits", [&ctx](const Request&, Response& res) { get_limits(ctx, res); });
  }
  http.Get("/healthz", [](const Request&, Response& res) {
    send_json(res, 200, {{"status", "ok"}});
  });
  http.Get("/readyz", [&ctx](const Request&, Response& res) { readyz(ctx, res); });
  http.Get("/metrics", [&ctx](const Request&, Response& res) { metrics(ctx, res); });
  if (routes == Routes::kApi) {
    // Last, so every API route above wins; everything else is a file of the app or a 404.
    auto web = std::make_shared<const WebApp>(ctx.config.web_dir.empty()
                                                  ? core::install_dir("PORTRAIT3D_WEB_DIR", "web")
                                                  : ctx.config.web_dir);
    http.Get("/.*", [web](const Request& req, Response& res) {
      if (!is_web_path(req.path)) {
        throw Error(ErrorCode::kNotFound, "no route " + req.method + " " + req.path);
      }
      get_web_file(*web, req, res);
    });
    http.set_pre_routing_handler(
        [&ctx](const Request& req, Response& res) { return before_routing(ctx, req, res); });
  }
  http.set_exception_handler([&ctx](const Request& req, Response& res, std::exception_ptr ep) {
    on_exception(ctx, req, res, ep);
  });
  http.set_error_handler(httplib::Server::HandlerWithResponse(
      [&ctx](const Request& req, Response& res) { return on_error(ctx, req, res); }));
  http.set_logger([&ctx](const Request& req, const Response& res) { log_request(ctx, req, res); });
}

}  // namespace p3d::server
