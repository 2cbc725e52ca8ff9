#include "server/job_runner.h"

#include <malloc.h>

#include <algorithm>
#include <fstream>
#include <random>

#include <spdlog/spdlog.h>

#include "pipeline/core/process_setup.h"
#include "pipeline/core/sha256.h"
#include "proto/error.h"
#include "server/json_log.h"

namespace p3d::server {
namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

int64_t now_ms() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

std::string new_job_id() {
  static std::mutex mutex;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mutex);
  char text[33];
  std::snprintf(text, sizeof(text), "%016llx%016llx", static_cast<unsigned long long>(rng()),
                static_cast<unsigned long long>(rng()));
  return text;
}

// Written to a temporary name and renamed: a reader never sees half a file.
void write_file_atomic(const fs::path& path, const std::string& bytes) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), std::streamsize(bytes.size()));
    if (!out.flush()) throw Error(ErrorCode::kInternal, "cannot write " + tmp.string());
  }
  fs::rename(tmp, path);
}

}  // namespace

JobRunner::JobRunner(JobStore& store, JobFn job_fn, RunnerOptions options, Metrics& metrics)
    : store_(store), job_fn_(std::move(job_fn)), options_(std::move(options)), metrics_(metrics) {}

JobRunner::~JobRunner() {
  if (!workers_.empty() || janitor_.joinable()) shutdown(std::chrono::milliseconds(0));
}

fs::path JobRunner::job_dir(const std::string& id) const {
  return options_.data_dir / "jobs" / id;
}

void JobRunner::remove_job_files(const std::string& id) {
  std::error_code ignored;
  fs::remove_all(job_dir(id), ignored);
}

void JobRunner::notify_locked() {
  ++changes_;
  change_cv_.notify_all();
}

void JobRunner::start() {
  fs::create_directories(options_.data_dir / "jobs");
  recover();
  std::lock_guard<std::mutex> lock(mutex_);
  accepting_ = true;
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this, i] { worker_loop(i); });
  janitor_ = std::thread([this] { janitor_loop(); });
}

void JobRunner::recover() {
  for (const JobRecord& job : store_.in_state(JobState::kRunning)) {
    LogJobScope scope(job.id);
    std::error_code ignored;
    fs::remove_all(job_dir(job.id) / "work", ignored);
    if (job.attempts >= options_.max_attempts) {
      const std::string message = "the server stopped during attempt " +
                                  std::to_string(job.attempts) + " of " +
                                  std::to_string(options_.max_attempts) + "; not retried";
      store_.finish(job.id, JobState::kFailed,
                    JobFailure{error_code_name(ErrorCode::kInterrupted), message},
                    job.stage_seconds, {}, now_ms());
      spdlog::warn("interrupted job failed: {}", message);
    } else {
      store_.requeue(job.id, job.attempts);
      spdlog::warn("interrupted job requeued after attempt {}", job.attempts);
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (const JobRecord& job : store_.in_state(JobState::kQueued)) queue_.push_back(job.id);
  // Folders of submissions that died before their job was stored.
  for (const auto& entry : fs::directory_iterator(options_.data_dir / "jobs")) {
    if (!store_.get(entry.path().filename().string())) {
      std::error_code ignored;
      fs::remove_all(entry.path(), ignored);
    }
  }
  if (!queue_.empty()) spdlog::info("recovered {} queued jobs", queue_.size());
}

std::pair<JobView, bool> JobRunner::submit(Submission s) {
  if (!s.idempotency_key.empty()) {
    if (auto existing = store_.find_idempotent(s.owner, s.idempotency_key)) {
      std::lock_guard<std::mutex> lock(mutex_);
      return {to_view(*existing), false};
    }
  }
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!accepting_) throw Error(ErrorCode::kUnavailable, "the server is shutting down");
    if (int64_t(queue_.size()) + reserved_ >= options_.queue_size) {
      throw Error(ErrorCode::kQueueFull, "the queue holds " + std::to_string(queue_.size()) +
                                             " jobs, its limit; retry later");
    }
    ++reserved_;
  }
  JobRecord job;
  job.id = new_job_id();
  job.owner = s.owner;
  job.idempotency_key = s.idempotency_key;
  job.params = s.params;
  job.content_file = "content." + s.content.extension;
  job.style_file = "style." + s.style.extension;
  job.created_ms = now_ms();
  std::pair<JobRecord, bool> stored;
  try {
    const fs::path input = job_dir(job.id) / "input";
    fs::create_directories(input);
    write_file_atomic(input / job.content_file, s.content.bytes);
    write_file_atomic(input / job.style_file, s.style.bytes);
    stored = store_.insert(job);
  } catch (...) {
    remove_job_files(job.id);
    std::lock_guard<std::mutex> lock(mutex_);
    --reserved_;
    throw;
  }
  std::lock_guard<std::mutex> lock(mutex_);
  --reserved_;
  if (!stored.second) {  // a concurrent retry with the same key won
    remove_job_files(job.id);
    return {to_view(stored.first), false};
  }
  queue_.push_back(job.id);
  notify_locked();
  work_cv_.notify_one();
  {
    LogJobScope scope(job.id);
    spdlog::info("job accepted");
  }
  return {to_view(stored.first), true};
}

JobView JobRunner::to_view(const JobRecord& r) {
  JobView v;
  v.id = r.id;
  v.state = r.state;
  v.stage = r.stage;
  v.created_ms = r.created_ms;
  v.started_ms = r.started_ms;
  v.finished_ms = r.finished_ms;
  v.attempts = r.attempts;
  v.params = r.params;
  v.stage_seconds = r.stage_seconds;
  v.error = r.error;
  v.artifacts = r.artifacts;
  if (r.state == JobState::kSucceeded) v.progress = 1;
  if (r.state == JobState::kQueued) {
    const auto it = std::find(queue_.begin(), queue_.end(), r.id);
    if (it != queue_.end()) v.queue_position = it - queue_.begin();
  }
  const auto running = running_.find(r.id);
  if (running != running_.end() && !is_terminal(r.state)) {
    // Popped from the queue but not yet marked in the store counts as running.
    v.state = JobState::kRunning;
    v.queue_position.reset();
    if (!running->second->stage.empty()) v.stage = running->second->stage;
    v.progress = running->second->progress;
    v.cancel_requested = running->second->cancel && !running->second->requeue;
    v.live = running->second->latest;
  }
  return v;
}

std::optional<JobView> JobRunner::view(const std::string& id,
                                       const std::optional<std::string>& owner) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner)) return std::nullopt;
  std::lock_guard<std::mutex> lock(mutex_);
  return to_view(*record);
}

std::vector<JobView> JobRunner::list(const std::optional<std::string>& owner,
                                     const std::optional<JobState>& state, int limit,
                                     int64_t before, int64_t* last_seq) {
  const std::vector<JobRecord> records = store_.list(owner, state, limit, before);
  *last_seq = records.empty() ? 0 : records.back().seq;
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<JobView> out;
  for (const JobRecord& r : records) out.push_back(to_view(r));
  return out;
}

CancelOutcome JobRunner::cancel(const std::string& id, const std::optional<std::string>& owner) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner)) return CancelOutcome::kNotFound;
  LogJobScope scope(id);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto queued = std::find(queue_.begin(), queue_.end(), id);
    if (queued != queue_.end()) {
      queue_.erase(queued);
      store_.finish(id, JobState::kCanceled, std::nullopt, json::object(), {}, now_ms());
      remove_job_files(id);
      notify_locked();
      spdlog::info("queued job canceled");
      return CancelOutcome::kCanceled;
    }
    const auto running = running_.find(id);
    if (running != running_.end()) {
      running->second->cancel = true;
      notify_locked();
      spdlog::info("cancel requested");
      return CancelOutcome::kCancelRequested;
    }
  }
  // Read again: the job may have finished since the first read.
  const std::optional<JobRecord> finished = store_.get(id);
  if (!finished || !is_terminal(finished->state)) return CancelOutcome::kNotFound;
  remove_job_files(id);
  store_.erase(id);
  std::lock_guard<std::mutex> lock(mutex_);
  notify_locked();
  spdlog::info("finished job deleted");
  return CancelOutcome::kDeleted;
}

std::optional<std::pair<ArtifactInfo, fs::path>> JobRunner::artifact(
    const std::string& id, const std::optional<std::string>& owner, const std::string& name) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner) || record->state != JobState::kSucceeded) {
    return std::nullopt;
  }
  for (const ArtifactInfo& a : record->artifacts) {
    // The path is built from the table entry, which was checked when the job finished.
    if (a.name == name) return std::make_pair(a, job_dir(id) / "output" / a.name);
  }
  return std::nullopt;
}

std::optional<fs::path> JobRunner::live_picture(const std::string& id,
                                                const std::optional<std::string>& owner,
                                                const std::string& name) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner)) return std::nullopt;
  std::lock_guard<std::mutex> lock(mutex_);
  const auto running = running_.find(id);
  if (running == running_.end()) return std::nullopt;
  const std::vector<std::string>& pictures = running->second->latest.pictures;
  // Only names the pipeline reported, so the request's name is never joined unchecked.
  if (std::find(pictures.begin(), pictures.end(), name) == pictures.end()) return std::nullopt;
  // A job that has just finished is still in running_ after its work folder became output/.
  const fs::path work = job_dir(id) / "work" / name;
  return fs::exists(work) ? work : job_dir(id) / "output" / name;
}

uint64_t JobRunner::wait_for_change(uint64_t seen, std::chrono::milliseconds timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  change_cv_.wait_for(lock, timeout, [&] { return changes_ != seen || !accepting_; });
  return changes_;
}

uint64_t JobRunner::change_count() {
  std::lock_guard<std::mutex> lock(mutex_);
  return changes_;
}

int64_t JobRunner::queue_depth() {
  std::lock_guard<std::mutex> lock(mutex_);
  return int64_t(queue_.size());
}

int64_t JobRunner::busy_workers() {
  std::lock_guard<std::mutex> lock(mutex_);
  return int64_t(running_.size());
}

int JobRunner::retry_after_seconds() {
  std::lock_guard<std::mutex> lock(mutex_);
  // About when the next queue slot frees: one job's time spread over the workers.
  const int job_seconds = last_job_seconds_ > 0 ? last_job_seconds_ : 10;
  return std::clamp(job_seconds / std::max(1, options_.workers), 1, 600);
}

bool JobRunner::stopping() {
  std::lock_guard<std::mutex> lock(mutex_);
  return !accepting_;
}

void JobRunner::worker_loop(int index) {
  core::set_compute_threads(options_.worker_threads);
  spdlog::debug("worker {} started with {} compute threads", index, options_.worker_threads);
  for (;;) {
    std::string id;
    std::shared_ptr<Running> running;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      work_cv_.wait(lock, [&] { return stopping_ || (accepting_ && !queue_.empty()); });
      if (stopping_) return;
      id = queue_.front();
      queue_.pop_front();
      running = std::make_shared<Running>();
      running_[id] = running;
      notify_locked();
    }
    run_job(id, running);
    // A job allocates hundreds of MB for a few seconds from whichever malloc arenas its threads
    // use; glibc keeps the freed pages, so resident memory crept up job after job (the soak
    // test). Give them back once the job is done.
    malloc_trim(0);
    std::lock_guard<std::mutex> lock(mutex_);
    running_.erase(id);
    notify_locked();
  }
}

void JobRunner::run_job(const std::string& id, const std::shared_ptr<Running>& running) {
  LogJobScope scope(id);
  std::optional<JobRecord> job = store_.get(id);
  if (!job || job->state != JobState::kQueued) return;
  job->attempts += 1;
  store_.mark_running(id, job->attempts, now_ms());
  const fs::path work = job_dir(id) / "work";
  const auto started = Clock::now();
  try {
    fs::remove_all(work);
    fs::create_directories(work);
    const JobInput input{job_dir(id) / "input" / job->content_file,
                         job_dir(id) / "input" / job->style_file, parse_job_params(job->params),
                         work};
    spdlog::info("job started, attempt {}", job->attempts);
    const ProgressFn progress = [this, &running, &id](const JobProgress& p) {
      bool new_stage = false;
      {
        std::lock_guard<std::mutex> lock(mutex_);
        new_stage = p.stage != running->stage;
        running->stage = p.stage;
        running->progress = std::clamp(p.fraction, 0.0, 1.0);
        running->latest = p;
        notify_locked();
      }
      if (new_stage) {
        store_.set_stage(id, p.stage);
        spdlog::info("stage {}", p.stage);
      }
    };
    const JobOutcome outcome = job_fn_(input, progress, running->cancel);
    finish_job(*job, running, work, &outcome, std::nullopt);
  } catch (const Error& e) {
    finish_job(*job, running, work, nullptr, JobFailure{error_code_name(e.code()), e.what()});
  } catch (const std::exception& e) {
    finish_job(*job, running, work, nullptr,
               JobFailure{error_code_name(ErrorCode::kInternal), e.what()});
  }
  const auto seconds = std::chrono::duration_cast<std::chrono::seconds>(Clock::now() - started);
  std::lock_guard<std::mutex> lock(mutex_);
  last_job_seconds_ = int(seconds.count());
}

void JobRunner::finish_job(const JobRecord& job, const std::shared_ptr<Running>& running,
                           fs::path work, const JobOutcome* outcome,
                           const std::optional<JobFailure>& failure) {
  bool requeue = false, canceled = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    requeue = running->requeue;
    canceled = running->cancel && !requeue;
  }
  std::error_code ignored;
  if (requeue) {
    // Shutdown cut it short: not the job's fault, so the attempt does not count.
    fs::remove_all(work, ignored);
    store_.requeue(job.id, job.attempts - 1);
    spdlog::info("job requeued by shutdown");
    return;
  }
  if (canceled) {
    remove_job_files(job.id);
    store_.finish(job.id, JobState::kCanceled, std::nullopt, json::object(), {}, now_ms());
    spdlog::info("running job canceled");
    return;
  }
  std::optional<JobFailure> error = failure;
  std::vector<ArtifactInfo> table;
  if (!error) {
    for (const std::string& name : outcome->artifacts) {
      const fs::path path = work / name;
      if (!is_artifact_name(name)) {
        spdlog::debug("{} is not a published artifact name; not served", name);
      } else if (!fs::is_regular_file(fs::symlink_status(path))) {
        error = JobFailure{error_code_name(ErrorCode::kInternal),
                           "the pipeline listed " + name + " but did not write it"};
        break;
      } else {
        table.push_back({name, int64_t(fs::file_size(path)), core::sha256_file_hex(path)});
      }
    }
  }
  if (error) {
    fs::remove_all(work, ignored);
    store_.finish(job.id, JobState::kFailed, error, json::object(), {}, now_ms());
    spdlog::warn("job failed: [{}] {}", error->code, error->message);
    return;
  }
  for (const auto& item : outcome->stage_seconds.items()) {
    if (item.value().is_number()) metrics_.observe_stage(item.key(), item.value().get<double>());
  }
  // One rename publishes every artifact at once.
  const fs::path output = job_dir(job.id) / "output";
  fs::remove_all(output, ignored);
  fs::rename(work, output);
  store_.finish(job.id, JobState::kSucceeded, std::nullopt, outcome->stage_seconds, table,
                now_ms());
  spdlog::info("job succeeded with {} artifacts", table.size());
}

void JobRunner::expire() {
  const int64_t cutoff = now_ms() - int64_t(options_.retention_s * 1000);
  for (const std::string& id : store_.finished_before(cutoff)) {
    LogJobScope scope(id);
    remove_job_files(id);
    store_.erase(id);
    spdlog::info("finished job expired");
  }
}

void JobRunner::janitor_loop() {
  const auto period = std::chrono::milliseconds(
      std::clamp(int64_t(options_.retention_s * 250), int64_t(200), int64_t(60000)));
  for (;;) {
    try {
      expire();
    } catch (const std::exception& e) {
      spdlog::error("expiring jobs failed: {}", e.what());
    }
    std::unique_lock<std::mutex> lock(mutex_);
    if (change_cv_.wait_for(lock, period, [&] { return stopping_; })) return;
  }
}

bool JobRunner::shutdown(std::chrono::milliseconds grace) {
  bool all_stopped = false;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    accepting_ = false;
    notify_locked();
    change_cv_.wait_for(lock, grace, [&] { return running_.empty(); });
    for (auto& [id, running] : running_) {
      running->requeue = true;
      running->cancel = true;
      spdlog::info("job {} did not finish within the grace period; requeuing", id);
    }
    all_stopped =
        change_cv_.wait_for(lock, std::chrono::seconds(10), [&] { return running_.empty(); });
    stopping_ = true;
    work_cv_.notify_all();
    change_cv_.notify_all();
  }
  for (std::thread& t : workers_) all_stopped ? t.join() : t.detach();
  workers_.clear();
  if (janitor_.joinable()) janitor_.join();
  return all_stopped;
}

}  // namespace p3d::server
