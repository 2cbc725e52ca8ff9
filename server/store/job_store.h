#pragma once
// The durable side of the service, behind one interface: job records, the queue with its leases,
// the jobs' input and result files, and change notifications. Two implementations:
//   SqliteJobStore   - one machine: an embedded SQLite database and files on local disk;
//   PostgresJobStore - many machines: everything in one PostgreSQL database, so API replicas
//                      and workers on any host share it (LISTEN/NOTIFY carries the changes).
// Every call is thread-safe. Errors throw p3d::Error.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "proto/job_resource.h"

namespace p3d::server {

struct JobRecord {
  int64_t seq = 0;  // insertion order; the queue order and the list cursor
  std::string id;
  std::string owner;            // hash of the API key that made it; "" without keys
  std::string idempotency_key;  // "" = none
  JobState state = JobState::kQueued;
  std::string stage;
  double progress = 0;  // 0..1 while running
  nlohmann::json live;  // while running: the pipeline's last report (JobProgress as JSON)
  int64_t version = 0;  // bumped by every change: the id of the job's events
  bool cancel_requested = false;
  std::string worker;                                // holder of the lease while running
  nlohmann::json params = nlohmann::json::object();  // normalised JobParams
  std::string kind = kStylizeJob;                    // kStylizeJob or kAnimationJob
  std::string parent;                                // an animation's animated job; else ""
  // Names of the input files. A stylization's two images are content_file and style_file; an
  // animation keeps the parent's rig.json and texture.png in the same two slots (its names
  // say which is which), so both kinds share one schema and one file path through the store.
  std::string content_file, style_file;
  std::string driving_file;  // the driving video; "" = none
  int attempts = 0;
  std::optional<JobFailure> error;
  nlohmann::json stage_seconds = nlohmann::json::object();
  std::vector<ArtifactInfo> artifacts;
  int64_t created_ms = 0, started_ms = 0, finished_ms = 0;
};

struct InputFile {
  std::string name;  // the record's content_file, style_file or driving_file
  std::string bytes;
};

enum class InsertOutcome { kInserted, kDuplicate, kQueueFull };

// Where a claimed job's pipeline reads its inputs and writes its outputs (local paths).
struct WorkPaths {
  std::filesystem::path content, style;  // an animation: its rig.json and texture.png
  std::filesystem::path driving;         // empty without a driving video
  std::filesystem::path work_dir;        // exists and is empty
};

struct Finish {
  JobState state = JobState::kSucceeded;
  std::optional<JobFailure> error;
  nlohmann::json stage_seconds = nlohmann::json::object();
  std::vector<ArtifactInfo> artifacts;  // succeeded: files of the work dir to publish
};

enum class CancelOutcome { kNotFound, kCanceled, kCancelRequested, kDeleted };

struct ReclaimedJob {
  std::string id;
  int attempts = 0;
  bool failed = false;    // out of attempts: failed as "interrupted" instead of requeued
  bool canceled = false;  // its cancel had been requested: canceled instead of run again
};

// One webhook call of the outbox: written in the same transaction as the change it reports, so
// a change is never without its delivery, nor a delivery without its change.
struct WebhookDelivery {
  std::string id;  // the webhook-id header: the same for every attempt of one delivery
  std::string job_id;
  std::string event;  // kWebhookEvents
  std::string url;
  std::string body;  // the job resource as GET /v1/jobs/{id} showed it after the change
  int attempts = 0;  // this one included
  int64_t created_ms = 0;
};

// How an attempt at a delivery went.
struct WebhookAttempt {
  enum class Outcome { kDelivered, kRetry, kFailed } outcome = Outcome::kDelivered;
  int64_t retry_in_ms = 0;  // kRetry: the next attempt is due this long from now
  std::string error;        // what went wrong, for the record (kRetry, kFailed)
};

// A counter that waiters block on until it moves: one for "something about a job changed",
// one for "a job may be waiting to be claimed".
class ChangeFeed {
 public:
  void bump();
  uint64_t count();
  // Returns the count once it differs from `seen`, `stop()` holds, or `timeout` passed.
  uint64_t wait(uint64_t seen, std::chrono::milliseconds timeout,
                const std::function<bool()>& stop = {});

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  uint64_t count_ = 0;
};

class JobStore {
 public:
  virtual ~JobStore() = default;

  // --- records ---------------------------------------------------------------------------------
  // Stores `job` as queued with its input files, in one step: unless (owner, idempotency key)
  // is taken (kDuplicate; `job` becomes the existing one) or `max_queued` jobs already wait
  // (kQueueFull). `job` gets its seq and version.
  virtual InsertOutcome insert(JobRecord& job, const std::vector<InputFile>& inputs,
                               int max_queued) = 0;
  virtual std::optional<JobRecord> get(const std::string& id) = 0;
  virtual std::optional<JobRecord> find_idempotent(const std::string& owner,
                                                   const std::string& key) = 0;
  // Newest first, seq < before (0 = from the newest). `owner` nullopt = every owner.
  virtual std::vector<JobRecord> list(const std::optional<std::string>& owner,
                                      const std::optional<JobState>& state, int limit,
                                      int64_t before) = 0;
  virtual std::map<std::string, int64_t> count_by_state() = 0;
  // How many queued jobs run before this queued one.
  virtual int64_t queue_position(const JobRecord& job) = 0;
  // Throws unless the store can take a write now (for /readyz).
  virtual void check_writable() = 0;

  // --- the queue -------------------------------------------------------------------------------
  // Takes the oldest queued job for `worker` (running, attempts + 1, a lease of `lease_ms`);
  // no two callers anywhere get the same job.
  virtual std::optional<JobRecord> claim(const std::string& worker, int64_t lease_ms) = 0;
  // Extends the lease. False when `worker` no longer holds it (it lapsed and the job moved on);
  // `cancel_requested` says whether someone asked to cancel the job.
  virtual bool renew(const std::string& id, const std::string& worker, int64_t lease_ms,
                     bool* cancel_requested) = 0;
  // Running jobs whose lease lapsed (every running job when `all`: the embedded store's owner
  // restarting) go back to the queue, or fail as "interrupted" after `max_attempts`; those
  // whose cancel was requested end canceled, with their files. `all` also frees the webhook
  // deliveries the previous process had claimed.
  virtual std::vector<ReclaimedJob> reclaim(bool all, int max_attempts) = 0;
  // `live`: the pipeline's report as JSON, for clients (null = none). `new_output`: the report
  // shows a new live picture, an "output" event for the job's webhook.
  virtual void set_progress(const std::string& id, const std::string& stage, double progress,
                            const nlohmann::json& live, bool new_output) = 0;
  // Back to the queue without counting the attempt (a shutdown cut it short).
  virtual void release(const std::string& id, const std::string& worker) = 0;
  // Ends a running job held by `worker`: publishes the succeeded job's artifacts from its work
  // dir, drops the work dir (and every file of a canceled job). False when the lease was lost.
  virtual bool finish(const std::string& id, const std::string& worker, const Finish& finish) = 0;
  // A queued job is canceled at once; a running one gets cancel_requested and its worker,
  // wherever it runs, is told (on_cancel); a finished one is deleted with its files.
  virtual CancelOutcome cancel(const std::string& id) = 0;
  // Deletes finished jobs that ended before `before_ms`, with their files, and the webhook
  // deliveries settled before it; one caller at a time across processes. Returns the jobs' ids.
  // A shared store also drops this process's local copies of jobs that no longer run.
  virtual std::vector<std::string> expire(int64_t before_ms) = 0;

  // --- the webhook outbox ----------------------------------------------------------------------
  // Every state change of a job whose params name a webhook adds a delivery for its event when
  // the job's webhook_events_filter has it: "start" (claim), "output" (set_progress with
  // new_output), "completed" (finish, cancel of a queued job, reclaim that ends the job).
  //
  // Takes up to `max` deliveries that are due for `holder`, attempts + 1, leased for
  // `lease_ms`: no two callers anywhere hold one delivery at once, and a job's deliveries go
  // out one at a time in the order of its changes (a later one waits for the earlier ones).
  virtual std::vector<WebhookDelivery> claim_webhooks(const std::string& holder, int64_t lease_ms,
                                                      int max) = 0;
  // Records an attempt of a delivery `holder` claimed: delivered, due again later, or given up.
  virtual void settle_webhook(const std::string& id, const std::string& holder,
                              const WebhookAttempt& attempt) = 0;

  // --- files -----------------------------------------------------------------------------------
  // Local paths for a claimed job: its inputs (fetched when they live elsewhere), an empty
  // work dir.
  virtual WorkPaths prepare_work(const JobRecord& job) = 0;
  // A picture the running job has just (re)written in its work dir (JobProgress::pictures):
  // made readable by every process until the job ends.
  virtual void publish_live_file(const std::string& id, const std::string& name) = 0;
  // Streams bytes [offset, offset + length) of a published artifact (kArtifact) or of the
  // latest live picture (kLive) to `sink` (false = stop); returns the bytes' total size.
  // Throws kNotFound when the job or the file is gone.
  enum class FileKind { kArtifact, kLive };
  virtual int64_t read_file(const std::string& id, FileKind kind, const std::string& name,
                            int64_t offset, int64_t length,
                            const std::function<bool(const char*, size_t)>& sink) = 0;

  // --- notifications ---------------------------------------------------------------------------
  ChangeFeed& changes() { return changes_; }    // any job changed, here or in another process
  ChangeFeed& work() { return work_; }          // a job was queued
  ChangeFeed& webhooks() { return webhooks_; }  // a webhook delivery was added
  // `callback(id)` runs (on a store thread) when a cancel of a running job is requested.
  void on_cancel(std::function<void(const std::string&)> callback);

 protected:
  void cancel_requested(const std::string& id);

  ChangeFeed changes_, work_, webhooks_;

 private:
  std::mutex callback_mutex_;
  std::function<void(const std::string&)> on_cancel_;
};

// "" or "sqlite" = SqliteJobStore in `data_dir`; "postgresql://..." or "postgres://..." (a libpq
// connection URI) = PostgresJobStore, whose workers keep local copies under `data_dir`. Throws
// p3d::Error(kInvalidArgument) for anything else. `connections`: how many a shared store opens
// (at once) for the calling threads to share.
std::unique_ptr<JobStore> open_job_store(const std::string& url,
                                         const std::filesystem::path& data_dir, int connections);
bool is_shared_store(const std::string& url);  // a store other processes can reach

int64_t unix_ms_now();

// Shared by the implementations.
nlohmann::json artifacts_to_json(const std::vector<ArtifactInfo>& artifacts);
std::vector<ArtifactInfo> artifacts_from_json(const nlohmann::json& json);
// Written to a temporary name and renamed: a reader never sees half a file.
void write_file_atomic(const std::filesystem::path& path, const std::string& bytes);
// The message of a job failed as "interrupted" after its last attempt.
std::string interrupted_message(int attempts, int max_attempts);
// What a client sees of a stored job (GET /v1/jobs/{id}), less its queue position.
JobView job_view(const JobRecord& record);
// The delivery that `event` of `job` (as the change left it) makes, when the job's webhook
// asks for that event.
std::optional<WebhookDelivery> webhook_delivery(const JobRecord& job, const std::string& event);

}  // namespace p3d::server
