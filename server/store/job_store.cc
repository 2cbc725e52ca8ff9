#include "server/store/job_store.h"

#include <algorithm>
#include <fstream>

#include "proto/error.h"
#include "server/store/postgres_job_store.h"
#include "server/store/sqlite_job_store.h"

namespace p3d::server {

void ChangeFeed::bump() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++count_;
  }
  cv_.notify_all();
}

uint64_t ChangeFeed::count() {
  std::lock_guard<std::mutex> lock(mutex_);
  return count_;
}

uint64_t ChangeFeed::wait(uint64_t seen, std::chrono::milliseconds timeout,
                          const std::function<bool()>& stop) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return count_ != seen || (stop && stop()); });
  return count_;
}

void JobStore::on_cancel(std::function<void(const std::string&)> callback) {
  std::lock_guard<std::mutex> lock(callback_mutex_);
  on_cancel_ = std::move(callback);
}

void JobStore::cancel_requested(const std::string& id) {
  std::function<void(const std::string&)> callback;
  {
    std::lock_guard<std::mutex> lock(callback_mutex_);
    callback = on_cancel_;
  }
  if (callback) callback(id);
}

bool is_shared_store(const std::string& url) {
  return url.rfind("postgresql://", 0) == 0 || url.rfind("postgres://", 0) == 0;
}

std::unique_ptr<JobStore> open_job_store(const std::string& url,
                                         const std::filesystem::path& data_dir, int connections) {
  if (url.empty() || url == "sqlite") return std::make_unique<SqliteJobStore>(data_dir);
  if (is_shared_store(url)) return std::make_unique<PostgresJobStore>(url, data_dir, connections);
  throw Error(ErrorCode::kInvalidArgument,
              "--store: expected sqlite or a postgresql:// URL, got '" + url.substr(0, 40) + "'");
}

nlohmann::json artifacts_to_json(const std::vector<ArtifactInfo>& artifacts) {
  nlohmann::json out = nlohmann::json::array();
  for (const ArtifactInfo& a : artifacts) {
    out.push_back({{"name", a.name}, {"size", a.size}, {"sha256", a.sha256}});
  }
  return out;
}

std::vector<ArtifactInfo> artifacts_from_json(const nlohmann::json& json) {
  std::vector<ArtifactInfo> out;
  for (const nlohmann::json& a : json) {
    out.push_back({a.at("name").get<std::string>(), a.at("size").get<int64_t>(),
                   a.at("sha256").get<std::string>()});
  }
  return out;
}

void write_file_atomic(const std::filesystem::path& path, const std::string& bytes) {
  const std::filesystem::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    if (!out.flush()) throw Error(ErrorCode::kInternal, "cannot write " + tmp.string());
  }
  std::filesystem::rename(tmp, path);
}

std::string interrupted_message(int attempts, int max_attempts) {
  return "the job's worker stopped during attempt " + std::to_string(attempts) + " of " +
         std::to_string(max_attempts) + "; not retried";
}

JobView job_view(const JobRecord& r) {
  JobView v;
  v.id = r.id;
  v.kind = r.kind;
  v.parent = r.parent;
  v.state = r.state;
  v.stage = r.stage;
  v.version = r.version;
  v.created_ms = r.created_ms;
  v.started_ms = r.started_ms;
  v.finished_ms = r.finished_ms;
  v.attempts = r.attempts;
  v.params = r.params;
  v.stage_seconds = r.stage_seconds;
  v.error = r.error;
  v.artifacts = r.artifacts;
  if (r.state == JobState::kSucceeded) v.progress = 1;
  if (r.state == JobState::kRunning) {
    v.progress = r.progress;
    v.cancel_requested = r.cancel_requested;
    if (!r.live.is_null()) v.live = job_progress_from_json(r.live);
  }
  return v;
}

std::optional<WebhookDelivery> webhook_delivery(const JobRecord& job, const std::string& event) {
  const auto url = job.params.find("webhook");
  const auto filter = job.params.find("webhook_events_filter");
  if (url == job.params.end() || filter == job.params.end() ||
      std::find(filter->begin(), filter->end(), event) == filter->end()) {
    return std::nullopt;
  }
  WebhookDelivery d;
  // The job's version names the change, so the id is unique and the same on every attempt.
  d.id = "msg_" + job.id + "_" + std::to_string(job.version);
  d.job_id = job.id;
  d.event = event;
  d.url = url->get<std::string>();
  // A queued job is never reported (no event leaves a job queued), so there is no queue position
  // to add.
  d.body =
      job_to_json(job_view(job)).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  d.created_ms = unix_ms_now();
  return d;
}

int64_t unix_ms_now() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace p3d::server
