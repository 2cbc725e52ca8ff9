#pragma once
// The shared store for many machines: records, queue, events and files all in one PostgreSQL
// database (15 or later), so API replicas and workers on any host need nothing else in common.
//   queue   - claim is UPDATE ... WHERE id = (SELECT ... FOR UPDATE SKIP LOCKED LIMIT 1): no two
//             workers get one job, none waits for another; a lease (lease_until) renewed by the
//             worker's heartbeat, and any process requeues jobs whose lease lapsed;
//   events  - every change NOTIFYs p3d_changes (a new job also p3d_queue, a cancel p3d_cancel
//             with the job id); a listener connection turns them into this process's feeds;
//   files   - job_files rows of at most 1 MiB (bytea, stored uncompressed so a range read
//             fetches only its part); streamed a chunk at a time both ways;
//   janitor - retention runs under an advisory lock, so one process at a time does it.
// The schema is created and upgraded by the program (schema_migrations), under an advisory lock
// so processes starting together do it once.

#include <atomic>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include "server/store/job_store.h"

namespace p3d::server {

class PostgresJobStore final : public JobStore {
 public:
  // `url`: a libpq connection URI. Scratch copies of inputs and work dirs go under
  // <data_dir>/scratch. Opens `connections` connections at once, for the calling threads to
  // share. Throws p3d::Error(kUnavailable) when the database cannot be reached.
  PostgresJobStore(const std::string& url, const std::filesystem::path& data_dir,
                   int connections = 8);
  ~PostgresJobStore() override;

  InsertOutcome insert(JobRecord& job, const std::vector<InputFile>& inputs,
                       int max_queued) override;
  std::optional<JobRecord> get(const std::string& id) override;
  std::optional<JobRecord> find_idempotent(const std::string& owner,
                                           const std::string& key) override;
  std::vector<JobRecord> list(const std::optional<std::string>& owner,
                              const std::optional<JobState>& state, int limit,
                              int64_t before) override;
  std::map<std::string, int64_t> count_by_state() override;
  int64_t queue_position(const JobRecord& job) override;
  void check_writable() override;

  std::optional<JobRecord> claim(const std::string& worker, int64_t lease_ms) override;
  bool renew(const std::string& id, const std::string& worker, int64_t lease_ms,
             bool* cancel_requested) override;
  std::vector<ReclaimedJob> reclaim(bool all, int max_attempts) override;
  void set_progress(const std::string& id, const std::string& stage, double progress,
                    const nlohmann::json& live, bool new_output) override;
  void release(const std::string& id, const std::string& worker) override;
  bool finish(const std::string& id, const std::string& worker, const Finish& finish) override;
  CancelOutcome cancel(const std::string& id) override;
  std::vector<std::string> expire(int64_t before_ms) override;

  std::vector<WebhookDelivery> claim_webhooks(const std::string& holder, int64_t lease_ms,
                                              int max) override;
  void settle_webhook(const std::string& id, const std::string& holder,
                      const WebhookAttempt& attempt) override;

  WorkPaths prepare_work(const JobRecord& job) override;
  void publish_live_file(const std::string& id, const std::string& name) override;
  int64_t read_file(const std::string& id, FileKind kind, const std::string& name, int64_t offset,
                    int64_t length, const std::function<bool(const char*, size_t)>& sink) override;

  int schema_version();

 private:
  class Pool;
  void migrate();
  void listen_loop();
  std::filesystem::path scratch_dir(const std::string& id) const;
  void remove_stale_scratch();

  std::string url_;
  std::filesystem::path data_dir_;
  std::unique_ptr<Pool> pool_;
  std::atomic<bool> stopping_{false};
  std::thread listener_;
};

}  // namespace p3d::server
