#pragma once
// The embedded store for one machine: job records in SQLite (WAL journal, so every accepted job
// survives a killed process) and files under <data dir>/jobs/<id>/ (input/, work/, output/).
// Writes go through one connection serialised by a mutex; reads through a fixed pool of
// read-only connections, so API reads never wait on the writer, and wait on each other only when
// more than the pool's size run at once. Change notifications stay in the process, which is the
// only one using the database.

#include <condition_variable>
#include <filesystem>
#include <mutex>
#include <vector>

#include "server/store/job_store.h"

struct sqlite3;

namespace p3d::server {

class SqliteJobStore final : public JobStore {
 public:
  // Opens or creates <data_dir>/jobs.db and upgrades its schema; removes folders of
  // submissions that died before their record was stored.
  explicit SqliteJobStore(const std::filesystem::path& data_dir);
  ~SqliteJobStore() override;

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

  // The read-only connections, all opened with the store: how many, how many are idle now, and
  // the most reads that waited for one at once so far.
  struct ReaderCounts {
    size_t open = 0;
    size_t idle = 0;
    size_t peak_waiting = 0;
  };
  ReaderCounts reader_counts();
  // Reads at once; more wait for a free connection (a read takes well under a millisecond).
  static constexpr size_t kReaders = 4;

 private:
  std::filesystem::path job_dir(const std::string& id) const;
  void remove_job_files(const std::string& id);
  void migrate();
  template <typename Fn>
  auto with_reader(Fn&& fn);

  std::filesystem::path data_dir_;
  std::mutex mutex_;
  sqlite3* db_ = nullptr;
  // Idle read-only connections. A reader holding the writer's mutex was a lock convoy: with 16
  // HTTP threads on 2 cores, one preempted reader stalled every request behind it.
  std::mutex readers_mutex_;
  std::condition_variable reader_free_;
  std::vector<sqlite3*> readers_;
  std::vector<sqlite3*> idle_readers_;
  size_t waiting_ = 0;
  size_t peak_waiting_ = 0;
};

}  // namespace p3d::server
