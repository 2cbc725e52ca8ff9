#pragma once
// The job queue and its worker pool. Jobs are durable in the JobStore and their files live under
// <data dir>/jobs/<id>/ (input/, output/); the queue order and live progress are in memory and
// are rebuilt from the store at start, so a killed process loses nothing it had accepted.
//
// Restart after a crash: queued jobs run in their order; a job that was running is run again
// until it has been started max_attempts times, then it fails with code "interrupted".

#include <atomic>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "proto/job.h"
#include "proto/job_resource.h"
#include "server/job_store.h"
#include "server/metrics.h"

namespace p3d::server {

struct RunnerOptions {
  std::filesystem::path data_dir;
  int workers = 1;
  int worker_threads = 1;
  int queue_size = 16;
  int max_attempts = 2;
  double retention_s = 7 * 86400.0;
};

// An image already checked by the HTTP layer.
struct UploadedImage {
  std::string bytes;
  std::string extension;  // "jpg", "png", "webp" (from the sniffed type)
};

struct Submission {
  std::string owner;
  std::string idempotency_key;
  nlohmann::json params;  // normalised JobParams
  UploadedImage content, style;
};

enum class CancelOutcome { kNotFound, kCanceled, kCancelRequested, kDeleted };

class JobRunner {
 public:
  JobRunner(JobStore& store, JobFn job_fn, RunnerOptions options, Metrics& metrics);
  ~JobRunner();
  JobRunner(const JobRunner&) = delete;
  JobRunner& operator=(const JobRunner&) = delete;

  // Recovers jobs left by a previous process, then starts the workers and the janitor.
  void start();

  // Accepts a job; returns it and whether it is new (false: an Idempotency-Key replay).
  // Throws p3d::Error(kQueueFull) when the queue is full, kUnavailable when shutting down.
  std::pair<JobView, bool> submit(Submission submission);
  // nullopt when there is no such job or `owner` may not see it (nullopt owner = anyone).
  std::optional<JobView> view(const std::string& id, const std::optional<std::string>& owner);
  std::vector<JobView> list(const std::optional<std::string>& owner,
                            const std::optional<JobState>& state, int limit, int64_t before,
                            int64_t* last_seq);
  CancelOutcome cancel(const std::string& id, const std::optional<std::string>& owner);
  // The file of a succeeded job's artifact; nullopt unless `name` is in the job's table.
  std::optional<std::pair<ArtifactInfo, std::filesystem::path>> artifact(
      const std::string& id, const std::optional<std::string>& owner, const std::string& name);
  // The file of a picture a running job has written so far (JobProgress::pictures); nullopt
  // when the job is not running or has not written it. It is replaced by rename, so a reader
  // gets one whole version; it can vanish when the job ends (then it is an artifact).
  std::optional<std::filesystem::path> live_picture(const std::string& id,
                                                    const std::optional<std::string>& owner,
                                                    const std::string& name);

  // Blocks until anything about any job changes or `timeout` passes; returns the change count.
  uint64_t wait_for_change(uint64_t seen, std::chrono::milliseconds timeout);
  uint64_t change_count();

  int64_t queue_depth();
  int64_t busy_workers();
  // Seconds a client should wait before retrying a submission that got 429.
  int retry_after_seconds();
  bool stopping();

  // Stops taking jobs, gives running jobs `grace` to finish, then cancels and requeues them.
  // Returns false if a job function ignored its cancel flag (its thread is left behind).
  bool shutdown(std::chrono::milliseconds grace);

 private:
  struct Running {
    std::atomic<bool> cancel{false};
    bool requeue = false;  // canceled by shutdown: run again at the next start
    std::string stage;
    double progress = 0;
    JobProgress latest;  // the pipeline's last report, for JobView::live
  };

  void worker_loop(int index);
  void janitor_loop();
  void run_job(const std::string& id, const std::shared_ptr<Running>& running);
  void finish_job(const JobRecord& job, const std::shared_ptr<Running>& running,
                  std::filesystem::path work_dir, const JobOutcome* outcome,
                  const std::optional<JobFailure>& failure);
  void recover();
  void expire();
  JobView to_view(const JobRecord& record);  // needs mutex_ held
  std::filesystem::path job_dir(const std::string& id) const;
  void remove_job_files(const std::string& id);
  void notify_locked();

  JobStore& store_;
  JobFn job_fn_;
  RunnerOptions options_;
  Metrics& metrics_;

  std::mutex mutex_;
  std::condition_variable work_cv_;    // workers wait for a queued job
  std::condition_variable change_cv_;  // event streams and shutdown wait for changes
  std::deque<std::string> queue_;
  int reserved_ = 0;  // submissions past admission but not yet queued
  std::map<std::string, std::shared_ptr<Running>> running_;
  uint64_t changes_ = 0;
  bool accepting_ = false;
  bool stopping_ = false;
  int last_job_seconds_ = 0;  // duration of the last finished job, for Retry-After
  std::vector<std::thread> workers_;
  std::thread janitor_;
};

}  // namespace p3d::server
