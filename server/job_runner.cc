#include "server/job_runner.h"

#include <malloc.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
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

std::string random_hex(int bytes) {
  static std::mutex mutex;
  static std::mt19937_64 rng{std::random_device{}()};
  std::lock_guard<std::mutex> lock(mutex);
  std::string out;
  char text[3];
  for (int i = 0; i < bytes; ++i) {
    std::snprintf(text, sizeof(text), "%02x", unsigned(rng() & 0xff));
    out += text;
  }
  return out;
}

// host:pid:random, so a restarted process with the same pid (containers) is another holder.
std::string make_worker_name() {
  char host[256] = "host";
  gethostname(host, sizeof(host) - 1);
  return std::string(host) + ":" + std::to_string(getpid()) + ":" + random_hex(4);
}

// Compute threads yield the CPU to the HTTP threads: a job uses every core for tens of
// seconds, and at equal priority a status request waits behind it for whole time slices
// (server/bench/bench_server.sh measures it). Not SCHED_IDLE: a starved compute thread holding
// the store's writer lock (progress writes) would stall every other write.
// Linux keeps the nice value per thread and new threads inherit it, so this covers the job's
// own thread pool, which the worker thread creates on its first parallel region.
void lower_compute_priority() {
  constexpr int kComputeNice = 19;
  if (setpriority(PRIO_PROCESS, id_t(syscall(SYS_gettid)), kComputeNice) != 0) {
    spdlog::debug("cannot lower the compute threads' priority");
  }
}

}  // namespace

JobRunner::JobRunner(JobStore& store, JobFn job_fn, RunnerOptions options, Metrics& metrics)
    : store_(store),
      job_fn_(std::move(job_fn)),
      options_(std::move(options)),
      metrics_(metrics),
      worker_name_(make_worker_name()) {}

JobRunner::~JobRunner() {
  if (!workers_.empty() || janitor_.joinable()) shutdown(std::chrono::milliseconds(0));
}

int64_t JobRunner::lease_ms() const {
  return std::max<int64_t>(1000, int64_t(options_.lease_s * 1000));
}

void JobRunner::start() {
  store_.on_cancel([this](const std::string& id) {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = running_.find(id);
    if (it != running_.end()) it->second->cancel = true;
  });
  if (options_.exclusive_store) recover();
  accepting_ = true;
  std::lock_guard<std::mutex> lock(mutex_);
  for (int i = 0; i < options_.workers; ++i) workers_.emplace_back([this, i] { worker_loop(i); });
  janitor_ = std::thread([this] { janitor_loop(); });
  if (options_.workers > 0) heartbeat_ = std::thread([this] { heartbeat_loop(); });
}

void JobRunner::reclaim(bool at_start) {
  // At start these are the previous process's jobs; later, those of workers that went silent.
  const char* what = at_start ? "interrupted job" : "job of a lost worker";
  for (const ReclaimedJob& job : store_.reclaim(at_start, options_.max_attempts)) {
    LogJobScope scope(job.id);
    if (job.canceled) {
      spdlog::info("{} canceled, as requested", what);
    } else if (job.failed) {
      spdlog::warn("{} failed: {}", what, interrupted_message(job.attempts, options_.max_attempts));
    } else {
      spdlog::warn("{} requeued after attempt {}", what, job.attempts);
    }
  }
}

void JobRunner::recover() {
  reclaim(true);
  const int64_t queued = queue_depth();
  if (queued > 0) spdlog::info("recovered {} queued jobs", queued);
}

std::optional<JobView> JobRunner::replayed(const Submission& s) {
  if (s.idempotency_key.empty()) return std::nullopt;
  const std::optional<JobRecord> existing = store_.find_idempotent(s.owner, s.idempotency_key);
  if (!existing) return std::nullopt;
  return to_view(*existing);
}

JobRecord JobRunner::new_record(Submission& s, std::vector<InputFile>& inputs) {
  JobRecord job;
  job.id = random_hex(16);
  job.owner = s.owner;
  job.idempotency_key = s.idempotency_key;
  job.params = s.params;
  job.created_ms = unix_ms_now();
  if (s.driving) {
    job.driving_file = "driving." + s.driving->extension;
    inputs.push_back({job.driving_file, std::move(s.driving->bytes)});
  }
  return job;
}

std::pair<JobView, bool> JobRunner::insert(JobRecord& job, const std::vector<InputFile>& inputs) {
  if (!accepting_) throw Error(ErrorCode::kUnavailable, "the server is shutting down");
  switch (store_.insert(job, inputs, options_.queue_size)) {
    case InsertOutcome::kQueueFull:
      throw Error(ErrorCode::kQueueFull, "the queue holds " + std::to_string(options_.queue_size) +
                                             " jobs, its limit; retry later");
    case InsertOutcome::kDuplicate:  // a concurrent retry with the same key won
      return {to_view(job), false};
    case InsertOutcome::kInserted:
      break;
  }
  LogJobScope scope(job.id);
  spdlog::info("{} job accepted", job.kind);
  return {to_view(job), true};
}

std::pair<JobView, bool> JobRunner::submit(Submission s) {
  if (std::optional<JobView> earlier = replayed(s)) return {*earlier, false};
  std::vector<InputFile> inputs;
  JobRecord job = new_record(s, inputs);
  job.content_file = "content." + s.content.extension;
  job.style_file = "style." + s.style.extension;
  inputs.push_back({job.content_file, std::move(s.content.bytes)});
  inputs.push_back({job.style_file, std::move(s.style.bytes)});
  return insert(job, inputs);
}

std::pair<JobView, bool> JobRunner::animate(const std::string& parent_id,
                                            const std::optional<std::string>& owner, Submission s) {
  // Before the parent is looked at: a replay gets its job even if the parent is gone since.
  if (std::optional<JobView> earlier = replayed(s)) return {*earlier, false};
  const std::optional<JobRecord> parent = store_.get(parent_id);
  if (!parent || (owner && parent->owner != *owner)) {
    throw Error(ErrorCode::kNotFound, "no job " + parent_id);
  }
  if (parent->kind == kAnimationJob) {
    throw Error(ErrorCode::kInvalidArgument, "job " + parent_id +
                                                 " is itself an animation; animate its parent " +
                                                 parent->parent + " instead");
  }
  if (parent->state != JobState::kSucceeded) {
    throw Error(ErrorCode::kConflict,
                "job " + parent_id + " is " + job_state_name(parent->state) +
                    (is_terminal(parent->state) ? "; only a succeeded stylization can be animated"
                                                : "; animate it once it has succeeded"));
  }
  std::vector<InputFile> inputs;
  // The two files an animation starts from, read from the parent's published artifacts, so
  // this works wherever the parent ran (a shared store keeps them in the database).
  for (const char* name : {"rig.json", "texture.png"}) {
    const auto found = std::find_if(parent->artifacts.begin(), parent->artifacts.end(),
                                    [&](const ArtifactInfo& a) { return a.name == name; });
    if (found == parent->artifacts.end()) {
      throw Error(ErrorCode::kInvalidArgument,
                  "job " + parent_id + " has no " + name +
                      " (it was made by an older version of the service); stylize its images "
                      "again to animate them");
    }
    InputFile file{name, ""};
    file.bytes.reserve(size_t(found->size));
    store_.read_file(parent_id, JobStore::FileKind::kArtifact, name, 0, found->size,
                     [&file](const char* data, size_t size) {
                       file.bytes.append(data, size);
                       return true;
                     });
    inputs.push_back(std::move(file));
  }
  // The parent's parameters tell what is animated; its webhook was for the parent alone.
  JobParams params = parse_job_params(parent->params);
  params.webhook.clear();
  params.webhook_events_filter = JobParams{}.webhook_events_filter;
  s.params = job_params_to_json(params);
  JobRecord job = new_record(s, inputs);
  job.kind = kAnimationJob;
  job.parent = parent_id;
  job.content_file = inputs[0].name;
  job.style_file = inputs[1].name;
  return insert(job, inputs);
}

JobView JobRunner::to_view(const JobRecord& r) {
  JobView v = job_view(r);
  if (r.state == JobState::kQueued) v.queue_position = store_.queue_position(r);
  return v;
}

std::optional<JobView> JobRunner::view(const std::string& id,
                                       const std::optional<std::string>& owner) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner)) return std::nullopt;
  return to_view(*record);
}

std::vector<JobView> JobRunner::list(const std::optional<std::string>& owner,
                                     const std::optional<JobState>& state, int limit,
                                     int64_t before, int64_t* last_seq) {
  const std::vector<JobRecord> records = store_.list(owner, state, limit, before);
  *last_seq = records.empty() ? 0 : records.back().seq;
  std::vector<JobView> out;
  for (const JobRecord& r : records) out.push_back(to_view(r));
  return out;
}

CancelOutcome JobRunner::cancel(const std::string& id, const std::optional<std::string>& owner) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner)) return CancelOutcome::kNotFound;
  LogJobScope scope(id);
  const CancelOutcome outcome = store_.cancel(id);
  switch (outcome) {
    case CancelOutcome::kCanceled:
      spdlog::info("queued job canceled");
      break;
    case CancelOutcome::kCancelRequested:
      spdlog::info("cancel requested");
      break;
    case CancelOutcome::kDeleted:
      spdlog::info("finished job deleted");
      break;
    case CancelOutcome::kNotFound:
      break;
  }
  return outcome;
}

std::optional<ArtifactInfo> JobRunner::artifact(const std::string& id,
                                                const std::optional<std::string>& owner,
                                                const std::string& name) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner) || record->state != JobState::kSucceeded) {
    return std::nullopt;
  }
  for (const ArtifactInfo& a : record->artifacts) {
    if (a.name == name) return a;
  }
  return std::nullopt;
}

void JobRunner::read_artifact(const std::string& id, const ArtifactInfo& artifact, int64_t offset,
                              int64_t length,
                              const std::function<bool(const char*, size_t)>& sink) {
  store_.read_file(id, JobStore::FileKind::kArtifact, artifact.name, offset, length, sink);
}

std::optional<std::string> JobRunner::live_picture(const std::string& id,
                                                   const std::optional<std::string>& owner,
                                                   const std::string& name) {
  const std::optional<JobRecord> record = store_.get(id);
  if (!record || (owner && record->owner != *owner) || record->live.is_null()) return std::nullopt;
  const JobProgress live = job_progress_from_json(record->live);
  // Only names the pipeline reported, so the request's name is never joined unchecked.
  if (std::none_of(live.pictures.begin(), live.pictures.end(),
                   [&](const LivePicture& p) { return p.name == name; })) {
    return std::nullopt;
  }
  std::string bytes;
  try {
    store_.read_file(id, JobStore::FileKind::kLive, name, 0, INT64_MAX,
                     [&bytes](const char* data, size_t size) {
                       bytes.append(data, size);
                       return true;
                     });
  } catch (const Error&) {  // the job ended since the lookup; the picture is an artifact now
    return std::nullopt;
  }
  return bytes;
}

uint64_t JobRunner::wait_for_change(uint64_t seen, std::chrono::milliseconds timeout) {
  return store_.changes().wait(seen, timeout, [this] { return !accepting_; });
}

uint64_t JobRunner::change_count() {
  return store_.changes().count();
}

int64_t JobRunner::queue_depth() {
  const auto counts = store_.count_by_state();
  const auto it = counts.find(job_state_name(JobState::kQueued));
  return it == counts.end() ? 0 : it->second;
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
  return !accepting_;
}

void JobRunner::worker_loop(int index) {
  core::set_compute_threads(options_.worker_threads);
  lower_compute_priority();
  spdlog::debug("worker {} started with {} compute threads", index, options_.worker_threads);
  while (!stopping_) {
    const uint64_t seen = store_.work().count();
    std::optional<JobRecord> job;
    if (accepting_) {
      try {
        job = store_.claim(worker_name_, lease_ms());
      } catch (const std::exception& e) {
        spdlog::error("claiming a job failed: {}", e.what());
      }
    }
    if (!job) {
      // Woken by a new job here or (shared store) anywhere; the timeout covers lost wake-ups.
      store_.work().wait(seen, std::chrono::seconds(1), [this] { return bool(stopping_); });
      continue;
    }
    auto running = std::make_shared<Running>();
    {
      std::lock_guard<std::mutex> lock(mutex_);
      running_[job->id] = running;
    }
    run_job(*job, running);
    // A job allocates hundreds of MB for a few seconds from whichever malloc arenas its threads
    // use; glibc keeps the freed pages, so resident memory crept up job after job (the soak
    // test). Give them back once the job is done.
    malloc_trim(0);
    {
      std::lock_guard<std::mutex> lock(mutex_);
      running_.erase(job->id);
    }
    running_cv_.notify_all();
  }
}

void JobRunner::heartbeat_loop() {
  // A third of the lease: two renewals may fail (a busy database) before it lapses. At most a
  // second, so a cancel whose notification was lost still lands within about a second.
  const auto period = std::chrono::milliseconds(std::min<int64_t>(lease_ms() / 3, 1000));
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_cv_.wait_for(lock, period, [this] { return bool(stopping_); })) {
    const auto jobs = running_;
    lock.unlock();
    for (const auto& [id, running] : jobs) {
      try {
        bool cancel = false;
        if (!store_.renew(id, worker_name_, lease_ms(), &cancel)) {
          // The job's end was just recorded (finish_job says so if the lease had lapsed).
          if (running->ending) continue;
          LogJobScope scope(id);
          spdlog::warn("lease lost; stopping the job");
          running->lost = true;
          running->cancel = true;
        } else if (cancel) {
          running->cancel = true;
        }
      } catch (const std::exception& e) {
        spdlog::error("renewing the lease of {} failed: {}", id, e.what());
      }
    }
    lock.lock();
  }
}

void JobRunner::run_job(const JobRecord& job, const std::shared_ptr<Running>& running) {
  LogJobScope scope(job.id);
  const auto started = Clock::now();
  fs::path work;
  try {
    const WorkPaths paths = store_.prepare_work(job);
    work = paths.work_dir;
    JobInput input;
    if (job.kind == kAnimationJob) {
      input.rig = paths.content;  // rig.json and texture.png (JobRecord::content_file)
      input.texture = paths.style;
    } else {
      input.content_image = paths.content;
      input.style_image = paths.style;
    }
    input.driving_video = paths.driving;
    input.driving_limits = options_.video_limits;
    input.params = parse_job_params(job.params);
    input.output_dir = work;
    spdlog::info("job started, attempt {}", job.attempts);
    const ProgressFn progress = [this, &running, &job](const JobProgress& p) {
      // Written when what a client can see changes: stage, shown permille, step or pictures.
      const int permille = int(std::clamp(p.fraction, 0.0, 1.0) * 1000);
      const bool new_stage = p.stage != running->stage;
      const bool new_pictures = p.pictures_written != running->pictures_written;
      if (!new_stage && !new_pictures && permille == running->progress_permille &&
          p.step == running->step) {
        return;
      }
      if (new_pictures) publish_pictures(job.id, p.pictures, running->pictures_written);
      running->stage = p.stage;
      running->progress_permille = permille;
      running->step = p.step;
      running->pictures_written = p.pictures_written;
      store_.set_progress(job.id, p.stage, std::clamp(p.fraction, 0.0, 1.0),
                          job_progress_to_json(p), new_pictures);
      if (new_stage) spdlog::info("stage {}", p.stage);
    };
    const JobOutcome outcome = job_fn_(input, progress, running->cancel);
    finish_job(job, running, work, &outcome, std::nullopt);
  } catch (const Error& e) {
    finish_job(job, running, work, nullptr, JobFailure{error_code_name(e.code()), e.what()});
  } catch (const std::exception& e) {
    finish_job(job, running, work, nullptr,
               JobFailure{error_code_name(ErrorCode::kInternal), e.what()});
  }
  const auto seconds = std::chrono::duration_cast<std::chrono::seconds>(Clock::now() - started);
  std::lock_guard<std::mutex> lock(mutex_);
  last_job_seconds_ = int(seconds.count());
}

void JobRunner::publish_pictures(const std::string& id, const std::vector<LivePicture>& pictures,
                                 int published_up_to) {
  // Only the pictures written since the last report travel to a shared store.
  for (const LivePicture& picture : pictures) {
    if (picture.version > published_up_to && is_live_picture_name(picture.name)) {
      store_.publish_live_file(id, picture.name);
    }
  }
}

void JobRunner::finish_job(const JobRecord& job, const std::shared_ptr<Running>& running,
                           const fs::path& work, const JobOutcome* outcome,
                           const std::optional<JobFailure>& failure) {
  running->ending = true;
  try {
    if (running->lost) {
      spdlog::warn("job given up: its lease lapsed and it may run elsewhere");
      return;
    }
    if (running->requeue) {
      // Shutdown cut it short: not the job's fault, so the attempt does not count.
      store_.release(job.id, worker_name_);
      spdlog::info("job requeued by shutdown");
      return;
    }
    Finish f;
    if (running->cancel) {
      f.state = JobState::kCanceled;
      if (store_.finish(job.id, worker_name_, f)) spdlog::info("running job canceled");
      return;
    }
    std::optional<JobFailure> error = failure;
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
          f.artifacts.push_back({name, int64_t(fs::file_size(path)), core::sha256_file_hex(path)});
        }
      }
    }
    if (error) {
      f.state = JobState::kFailed;
      f.error = error;
      f.artifacts.clear();
      if (store_.finish(job.id, worker_name_, f)) {
        spdlog::warn("job failed: [{}] {}", error->code, error->message);
      }
      return;
    }
    for (const auto& item : outcome->stage_seconds.items()) {
      if (item.value().is_number()) metrics_.observe_stage(item.key(), item.value().get<double>());
    }
    f.stage_seconds = outcome->stage_seconds;
    if (store_.finish(job.id, worker_name_, f)) {
      spdlog::info("job succeeded with {} artifacts", f.artifacts.size());
    } else {
      spdlog::warn("job finished after its lease lapsed; its result is dropped");
    }
  } catch (const std::exception& e) {
    // The store is unreachable: the lease lapses and another worker runs the job again.
    spdlog::error("recording the job's end failed: {}", e.what());
  }
}

void JobRunner::expire() {
  const int64_t cutoff = unix_ms_now() - int64_t(options_.retention_s * 1000);
  for (const std::string& id : store_.expire(cutoff)) {
    LogJobScope scope(id);
    spdlog::info("finished job expired");
  }
  if (!options_.exclusive_store) reclaim(false);
}

void JobRunner::janitor_loop() {
  auto period = std::chrono::milliseconds(
      std::clamp(int64_t(options_.retention_s * 250), int64_t(200), int64_t(60000)));
  // Lapsed leases are looked for a few times per lease.
  if (!options_.exclusive_store)
    period = std::min(period, std::chrono::milliseconds(lease_ms() / 3));
  std::unique_lock<std::mutex> lock(mutex_);
  for (;;) {
    lock.unlock();
    try {
      expire();
    } catch (const std::exception& e) {
      spdlog::error("expiring jobs failed: {}", e.what());
    }
    lock.lock();
    if (stop_cv_.wait_for(lock, period, [&] { return bool(stopping_); })) return;
  }
}

bool JobRunner::shutdown(std::chrono::milliseconds grace) {
  bool all_stopped = false;
  accepting_ = false;
  store_.changes().bump();  // event streams see the shutdown
  {
    std::unique_lock<std::mutex> lock(mutex_);
    running_cv_.wait_for(lock, grace, [&] { return running_.empty(); });
    for (auto& [id, running] : running_) {
      running->requeue = true;
      running->cancel = true;
      spdlog::info("job {} did not finish within the grace period; requeuing", id);
    }
    all_stopped =
        running_cv_.wait_for(lock, std::chrono::seconds(10), [&] { return running_.empty(); });
    stopping_ = true;
  }
  stop_cv_.notify_all();
  store_.work().bump();
  for (std::thread& t : workers_) all_stopped ? t.join() : t.detach();
  workers_.clear();
  if (janitor_.joinable()) janitor_.join();
  if (heartbeat_.joinable()) heartbeat_.join();
  store_.on_cancel(nullptr);
  return all_stopped;
}

}  // namespace p3d::server
