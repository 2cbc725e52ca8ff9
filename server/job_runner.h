#pragma once
// The job queue's two ends over a JobStore: submissions, views, cancels and event waits for the
// HTTP API, and a pool of workers that claim jobs from the store, run them through the JobFn
// and renew their lease while they run. The same class serves every layout: `serve` with
// workers (one machine, or API + workers on a shared store), `serve --workers 0` (an API
// replica) and `worker` (workers only, no API).
//
// A job whose worker died (killed process, lost host) is run again until it has been started
// max_attempts times, then it fails with code "interrupted": the embedded store finds such jobs
// when it is opened again, a shared store when their lease lapses.

#include <atomic>
#include <condition_variable>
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
#include "server/metrics.h"
#include "server/store/job_store.h"

namespace p3d::server {

struct RunnerOptions {
  int workers = 1;  // jobs at a time; 0 = none (an API replica)
  int worker_threads = 1;
  int queue_size = 16;
  int max_attempts = 2;
  double retention_s = 7 * 86400.0;
  double lease_s = 15;  // a worker that stops renewing for this long loses its job
  // The store is this process's alone (embedded): every running job found at start is left
  // over from a previous process. Otherwise only lapsed leases are.
  bool exclusive_store = true;
  VideoLimits video_limits;  // what a job's driving video may be, as the pipeline decodes it
};

// An image or a video already checked by the HTTP layer.
struct UploadedFile {
  std::string bytes;
  std::string extension;  // from the sniffed type: "jpg", "png", "webp"; "mp4", "webm"
};

struct Submission {
  std::string owner;
  std::string idempotency_key;
  nlohmann::json params;        // normalised JobParams; an animation takes its parent's
  UploadedFile content, style;  // unused by animate(), which copies the parent's result
  std::optional<UploadedFile> driving;
};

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
  // Accepts an animation job of `parent` by the submission's driving video: the parent must
  // be a succeeded stylization that `owner` may see (nullopt = anyone); its rig.json and
  // texture.png are copied, through the store, into the new job's inputs. Throws
  // p3d::Error(kNotFound) for no such job, kConflict when it has not succeeded,
  // kInvalidArgument when it cannot be animated, and what submit throws.
  std::pair<JobView, bool> animate(const std::string& parent,
                                   const std::optional<std::string>& owner, Submission submission);
  // nullopt when there is no such job or `owner` may not see it (nullopt owner = anyone).
  std::optional<JobView> view(const std::string& id, const std::optional<std::string>& owner);
  std::vector<JobView> list(const std::optional<std::string>& owner,
                            const std::optional<JobState>& state, int limit, int64_t before,
                            int64_t* last_seq);
  CancelOutcome cancel(const std::string& id, const std::optional<std::string>& owner);
  // A succeeded job's artifact; nullopt unless `name` is in the job's table.
  std::optional<ArtifactInfo> artifact(const std::string& id,
                                       const std::optional<std::string>& owner,
                                       const std::string& name);
  // Streams part of an artifact found by artifact(); throws kNotFound when it is gone since.
  void read_artifact(const std::string& id, const ArtifactInfo& artifact, int64_t offset,
                     int64_t length, const std::function<bool(const char*, size_t)>& sink);
  // The latest bytes of a picture a running job has shown so far (JobProgress::pictures);
  // nullopt when the job is not running or has not written it. Read in one piece, so a client
  // gets one whole version although the job replaces it as it goes.
  std::optional<std::string> live_picture(const std::string& id,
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
  // This process, as the holder of leases in the store.
  const std::string& worker_name() const { return worker_name_; }

  // Stops taking jobs, gives running jobs `grace` to finish, then cancels and requeues them.
  // Returns false if a job function ignored its cancel flag (its thread is left behind).
  bool shutdown(std::chrono::milliseconds grace);

 private:
  struct Running {
    std::atomic<bool> cancel{false};
    std::atomic<bool> requeue{false};  // canceled by shutdown: back to the queue
    std::atomic<bool> lost{false};     // the lease lapsed; another worker may have the job
    std::atomic<bool> ending{false};   // finish_job is recording the end: the lease goes with it
    std::string stage;                 // last stage and progress written to the store
    int progress_permille = -1;
    int step = -1, pictures_written = 0;
  };

  void worker_loop(int index);
  void janitor_loop();
  void heartbeat_loop();
  // The Idempotency-Key's earlier job, if the submission has a key that was used before.
  std::optional<JobView> replayed(const Submission& s);
  // A new queued record of the submission, its inputs and the driving video's (if any).
  JobRecord new_record(Submission& s, std::vector<InputFile>& inputs);
  std::pair<JobView, bool> insert(JobRecord& job, const std::vector<InputFile>& inputs);
  void run_job(const JobRecord& job, const std::shared_ptr<Running>& running);
  // Publishes the pictures whose version is above `published_up_to` (JobProgress::pictures).
  void publish_pictures(const std::string& id, const std::vector<LivePicture>& pictures,
                        int published_up_to);
  void finish_job(const JobRecord& job, const std::shared_ptr<Running>& running,
                  const std::filesystem::path& work, const JobOutcome* outcome,
                  const std::optional<JobFailure>& failure);
  void recover();
  void reclaim(bool at_start);
  void expire();
  JobView to_view(const JobRecord& record);
  int64_t lease_ms() const;

  JobStore& store_;
  JobFn job_fn_;
  RunnerOptions options_;
  Metrics& metrics_;
  const std::string worker_name_;  // this process, as the holder of leases

  std::atomic<bool> accepting_{false};
  std::atomic<bool> stopping_{false};
  std::mutex mutex_;
  std::condition_variable running_cv_;  // a local job started or ended; shutdown waits on it
  std::condition_variable stop_cv_;     // the janitor and heartbeat sleep on it
  std::map<std::string, std::shared_ptr<Running>> running_;
  int last_job_seconds_ = 0;  // duration of the last finished job, for Retry-After
  std::vector<std::thread> workers_;
  std::thread janitor_, heartbeat_;
};

}  // namespace p3d::server
