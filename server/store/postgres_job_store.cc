#include "server/store/postgres_job_store.h"

#include <condition_variable>
#include <fstream>
#include <mutex>
#include <set>

#include <spdlog/spdlog.h>
#include <pqxx/pqxx>

#include "proto/error.h"

namespace p3d::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

constexpr int64_t kChunkBytes = 1 << 20;
// Advisory lock keys: one per kind of work done by one process at a time.
constexpr int64_t kMigrationLock = 0x70336401;
constexpr int64_t kAdmissionLock = 0x70336402;
constexpr int64_t kJanitorLock = 0x70336403;

constexpr const char* kColumns =
    "seq, id, owner, COALESCE(idempotency_key, ''), state, stage, params, content_file, "
    "style_file, attempts, error_code, error_message, stage_seconds, artifacts, created_ms, "
    "started_ms, finished_ms, progress, version, cancel_requested, worker, live, kind, parent, "
    "driving_file";

// One step per release that changed the schema; see SqliteJobStore for the rules.
const char* const kMigrations[] = {
    // 1: jobs with their queue and lease columns, and their files.
    "CREATE TABLE jobs ("
    " seq BIGSERIAL PRIMARY KEY, id TEXT NOT NULL UNIQUE, owner TEXT NOT NULL,"
    " idempotency_key TEXT, state TEXT NOT NULL, stage TEXT NOT NULL DEFAULT '',"
    " progress DOUBLE PRECISION NOT NULL DEFAULT 0, live TEXT NOT NULL DEFAULT 'null',"
    " version BIGINT NOT NULL DEFAULT 1,"
    " cancel_requested BOOLEAN NOT NULL DEFAULT false, worker TEXT NOT NULL DEFAULT '',"
    " lease_until TIMESTAMPTZ, params TEXT NOT NULL, content_file TEXT NOT NULL,"
    " style_file TEXT NOT NULL, attempts INTEGER NOT NULL DEFAULT 0, error_code TEXT,"
    " error_message TEXT, stage_seconds TEXT NOT NULL DEFAULT '{}',"
    " artifacts TEXT NOT NULL DEFAULT '[]', created_ms BIGINT NOT NULL,"
    " started_ms BIGINT NOT NULL DEFAULT 0, finished_ms BIGINT NOT NULL DEFAULT 0);"
    "CREATE UNIQUE INDEX jobs_idempotency ON jobs(owner, idempotency_key)"
    " WHERE idempotency_key IS NOT NULL;"
    "CREATE INDEX jobs_state ON jobs(state, seq);"
    "CREATE TABLE job_files ("
    " job_id TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE, kind TEXT NOT NULL,"
    " name TEXT NOT NULL, chunk INTEGER NOT NULL, data BYTEA NOT NULL,"
    " PRIMARY KEY (job_id, kind, name, chunk));"
    // PNG, JPEG and glb hardly compress; uncompressed TOAST lets substring() read a slice.
    "ALTER TABLE job_files ALTER COLUMN data SET STORAGE EXTERNAL;",
    // 2: the webhook outbox (no foreign key: a delivery outlives a job deleted by retention).
    "CREATE TABLE webhook_deliveries ("
    " seq BIGSERIAL PRIMARY KEY, id TEXT NOT NULL UNIQUE, job_id TEXT NOT NULL,"
    " event TEXT NOT NULL, url TEXT NOT NULL, body TEXT NOT NULL,"
    " state TEXT NOT NULL DEFAULT 'pending', attempts INTEGER NOT NULL DEFAULT 0,"
    " due_at TIMESTAMPTZ NOT NULL DEFAULT clock_timestamp(), holder TEXT NOT NULL DEFAULT '',"
    " lease_until TIMESTAMPTZ, last_error TEXT NOT NULL DEFAULT '', created_ms BIGINT NOT NULL,"
    " settled_ms BIGINT NOT NULL DEFAULT 0);"
    "CREATE INDEX webhook_deliveries_pending ON webhook_deliveries(job_id, seq)"
    " WHERE state = 'pending';"
    "CREATE INDEX webhook_deliveries_settled ON webhook_deliveries(settled_ms)"
    " WHERE state <> 'pending';",
    // 3: driving videos and animation jobs (an older job is a stylization without a video).
    "ALTER TABLE jobs ADD COLUMN kind TEXT NOT NULL DEFAULT 'stylize',"
    " ADD COLUMN parent TEXT NOT NULL DEFAULT '',"
    " ADD COLUMN driving_file TEXT NOT NULL DEFAULT '';",
};

JobRecord to_record(const pqxx::row& row) {
  JobRecord r;
  r.seq = row[0].as<int64_t>();
  r.id = row[1].as<std::string>();
  r.owner = row[2].as<std::string>();
  r.idempotency_key = row[3].as<std::string>();
  r.state = parse_job_state(row[4].as<std::string>(), "state");
  r.stage = row[5].as<std::string>();
  r.params = json::parse(row[6].as<std::string>());
  r.content_file = row[7].as<std::string>();
  r.style_file = row[8].as<std::string>();
  r.attempts = row[9].as<int>();
  if (!row[10].is_null())
    r.error = JobFailure{row[10].as<std::string>(), row[11].as<std::string>()};
  r.stage_seconds = json::parse(row[12].as<std::string>());
  r.artifacts = artifacts_from_json(json::parse(row[13].as<std::string>()));
  r.created_ms = row[14].as<int64_t>();
  r.started_ms = row[15].as<int64_t>();
  r.finished_ms = row[16].as<int64_t>();
  r.progress = row[17].as<double>();
  r.version = row[18].as<int64_t>();
  r.cancel_requested = row[19].as<bool>();
  r.worker = row[20].as<std::string>();
  r.live = json::parse(row[21].as<std::string>());
  r.kind = row[22].as<std::string>();
  r.parent = row[23].as<std::string>();
  r.driving_file = row[24].as<std::string>();
  return r;
}

std::vector<JobRecord> to_records(const pqxx::result& result) {
  std::vector<JobRecord> out;
  for (const auto& row : result) out.push_back(to_record(row));
  return out;
}

std::optional<JobRecord> first_record(const pqxx::result& result) {
  if (result.empty()) return std::nullopt;
  return to_record(result[0]);
}

std::string select_jobs(const std::string& where) {
  return std::string("SELECT ") + kColumns + " FROM jobs " + where;
}

// The statements every poll of a job runs, parsed and planned once per connection instead of
// each time (parsing and planning led PostgreSQL's profile under the load test).
void prepare_polled_statements(pqxx::connection& c) {
  c.prepare("job_by_id", select_jobs("WHERE id = $1"));
  c.prepare("queue_position", "SELECT COUNT(*) FROM jobs WHERE state = 'queued' AND seq < $1");
}

// Inserts the file at `path` (or `bytes`) as chunks of kind/name; at least one chunk, so an
// empty file exists too.
void put_chunks(pqxx::work& tx, const std::string& id, const std::string& kind,
                const std::string& name, std::istream& in) {
  std::string buffer(size_t(kChunkBytes), '\0');
  int chunk = 0;
  do {
    in.read(buffer.data(), std::streamsize(buffer.size()));
    const auto got = size_t(in.gcount());
    if (chunk > 0 && got == 0) break;
    tx.exec_params(
        "INSERT INTO job_files (job_id, kind, name, chunk, data) VALUES ($1, $2, $3, $4, $5)", id,
        kind, name, chunk, pqxx::binarystring(buffer.data(), got));
    ++chunk;
  } while (in);
}

void notify(pqxx::transaction_base& tx, const char* channel, const std::string& payload) {
  tx.exec_params("SELECT pg_notify($1, $2)", std::string(channel), payload);
}

// Adds the outbox row of `event` when the job's webhook asks for it, inside the transaction of
// the change; every process's deliverers hear of it at commit.
void add_webhook(pqxx::work& tx, const JobRecord& job, const std::string& event) {
  const std::optional<WebhookDelivery> d = webhook_delivery(job, event);
  if (!d) return;
  tx.exec_params(
      "INSERT INTO webhook_deliveries (id, job_id, event, url, body, created_ms)"
      " VALUES ($1, $2, $3, $4, $5, $6)",
      d->id, d->job_id, d->event, d->url, d->body, d->created_ms);
  notify(tx, "p3d_webhooks", d->id);
}

// The database's own clock decides leases, so hosts whose clocks differ agree on them.
const char* const kLeaseUntil = "clock_timestamp() + $3 * interval '1 millisecond'";

}  // namespace

// A few connections shared by the calling threads; a broken one is replaced on next use.
class PostgresJobStore::Pool {
 public:
  Pool(std::string url, int size) : url_(std::move(url)), size_(size) {}

  // Opens every connection now: opened on demand under load, each new backend stalled the
  // requests waiting for it (an API replica's first seconds of traffic).
  void open_all() {
    for (;;) {
      {
        std::lock_guard<std::mutex> lock(mutex_);
        if (open_ >= size_) return;
        ++open_;
      }
      release(connect_or_give_back());
    }
  }

  template <typename Fn>
  auto with(Fn&& fn) {
    std::unique_ptr<pqxx::connection> conn = acquire();
    try {
      if constexpr (std::is_void_v<decltype(fn(*conn))>) {
        fn(*conn);
        release(std::move(conn));
      } else {
        auto result = fn(*conn);
        release(std::move(conn));
        return result;
      }
    } catch (const pqxx::broken_connection& e) {
      release(nullptr);
      throw Error(ErrorCode::kUnavailable, std::string("job store unreachable: ") + e.what());
    } catch (const Error&) {
      release(std::move(conn));
      throw;
    } catch (const pqxx::failure& e) {
      if (!conn->is_open()) conn.reset();
      release(std::move(conn));
      throw Error(ErrorCode::kInternal, std::string("job store: ") + e.what());
    } catch (...) {
      release(std::move(conn));
      throw;
    }
  }

  std::unique_ptr<pqxx::connection> connect() {
    try {
      auto conn = std::make_unique<pqxx::connection>(url_);
      prepare_polled_statements(*conn);
      return conn;
    } catch (const std::exception& e) {
      throw Error(ErrorCode::kUnavailable, std::string("job store unreachable: ") + e.what());
    }
  }

 private:
  std::unique_ptr<pqxx::connection> acquire() {
    std::unique_lock<std::mutex> lock(mutex_);
    cv_.wait(lock, [&] { return !idle_.empty() || open_ < size_; });
    if (!idle_.empty()) {
      auto conn = std::move(idle_.back());
      idle_.pop_back();
      return conn;
    }
    ++open_;
    lock.unlock();
    return connect_or_give_back();
  }

  // connect() for a slot already counted in open_; frees the slot when that fails.
  std::unique_ptr<pqxx::connection> connect_or_give_back() {
    try {
      return connect();
    } catch (...) {
      release(nullptr);
      throw;
    }
  }

  // nullptr: the connection was dropped.
  void release(std::unique_ptr<pqxx::connection> conn) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (conn) {
        idle_.push_back(std::move(conn));
      } else {
        --open_;
      }
    }
    cv_.notify_one();
  }

  const std::string url_;
  const int size_;
  std::mutex mutex_;
  std::condition_variable cv_;
  std::vector<std::unique_ptr<pqxx::connection>> idle_;
  int open_ = 0;
};

PostgresJobStore::PostgresJobStore(const std::string& url, const fs::path& data_dir,
                                   int connections)
    : url_(url), data_dir_(data_dir), pool_(std::make_unique<Pool>(url, connections)) {
  migrate();
  pool_->open_all();
  listener_ = std::thread([this] { listen_loop(); });
}

PostgresJobStore::~PostgresJobStore() {
  stopping_ = true;
  if (listener_.joinable()) listener_.join();
}

void PostgresJobStore::migrate() {
  pool_->with([](pqxx::connection& c) {
    // pqxx allows one transaction object per connection at a time, hence the scopes.
    const auto session = [&c](const std::string& sql) {
      pqxx::nontransaction q(c);
      return q.exec_params(sql, kMigrationLock);
    };
    session("SELECT pg_advisory_lock($1)");
    try {
      int current = 0;
      {
        pqxx::nontransaction q(c);
        q.exec(
            "CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY,"
            " applied_at TIMESTAMPTZ NOT NULL DEFAULT now())");
        current = q.exec("SELECT COALESCE(MAX(version), 0) FROM schema_migrations")[0][0].as<int>();
      }
      for (int version = current + 1; version <= int(std::size(kMigrations)); ++version) {
        pqxx::work tx(c);
        tx.exec(kMigrations[version - 1]);
        tx.exec_params("INSERT INTO schema_migrations (version) VALUES ($1)", version);
        tx.commit();
        spdlog::info("job store: schema upgraded to version {}", version);
      }
    } catch (...) {
      session("SELECT pg_advisory_unlock($1)");
      throw;
    }
    session("SELECT pg_advisory_unlock($1)");
  });
}

int PostgresJobStore::schema_version() {
  return pool_->with([](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    return q.exec("SELECT COALESCE(MAX(version), 0) FROM schema_migrations")[0][0].as<int>();
  });
}

namespace {

// Routes the three channels to the store's feeds and cancel callback.
class Receiver final : public pqxx::notification_receiver {
 public:
  Receiver(pqxx::connection_base& c, const std::string& channel,
           std::function<void(const std::string&)> fn)
      : pqxx::notification_receiver(c, channel), fn_(std::move(fn)) {}
  void operator()(const std::string& payload, int) override { fn_(payload); }

 private:
  std::function<void(const std::string&)> fn_;
};

}  // namespace

void PostgresJobStore::listen_loop() {
  while (!stopping_) {
    try {
      auto conn = pool_->connect();
      Receiver changes(*conn, "p3d_changes", [this](const std::string&) { changes_.bump(); });
      Receiver queue(*conn, "p3d_queue", [this](const std::string&) { work_.bump(); });
      Receiver cancels(*conn, "p3d_cancel",
                       [this](const std::string& id) { cancel_requested(id); });
      Receiver webhooks(*conn, "p3d_webhooks", [this](const std::string&) { webhooks_.bump(); });
      // Whatever happened while we were not listening: let every waiter look again.
      changes_.bump();
      work_.bump();
      webhooks_.bump();
      while (!stopping_) conn->await_notification(0, 200000);
    } catch (const std::exception& e) {
      if (stopping_) return;
      spdlog::warn("job store: notifications lost ({}); reconnecting", e.what());
      std::this_thread::sleep_for(std::chrono::seconds(1));
    }
  }
}

fs::path PostgresJobStore::scratch_dir(const std::string& id) const {
  return data_dir_ / "scratch" / id;
}

InsertOutcome PostgresJobStore::insert(JobRecord& job, const std::vector<InputFile>& inputs,
                                       int max_queued) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    // Admission is one decision across replicas: the queue count and the idempotency key are
    // checked and the job inserted while no other submission is being admitted.
    tx.exec_params("SELECT pg_advisory_xact_lock($1)", kAdmissionLock);
    if (!job.idempotency_key.empty()) {
      if (auto existing =
              first_record(tx.exec_params(select_jobs("WHERE owner = $1 AND idempotency_key = $2"),
                                          job.owner, job.idempotency_key))) {
        job = *existing;
        return InsertOutcome::kDuplicate;
      }
    }
    const auto queued = tx.exec("SELECT COUNT(*) FROM jobs WHERE state = 'queued'")[0][0];
    if (queued.as<int64_t>() >= max_queued) return InsertOutcome::kQueueFull;
    job = *first_record(tx.exec_params(
        "INSERT INTO jobs (id, owner, idempotency_key, state, params, content_file, style_file,"
        " created_ms, kind, parent, driving_file)"
        " VALUES ($1, $2, NULLIF($3, ''), 'queued', $4, $5, $6, $7, $8, $9, $10) RETURNING " +
            std::string(kColumns),
        job.id, job.owner, job.idempotency_key, job.params.dump(), job.content_file, job.style_file,
        job.created_ms, job.kind, job.parent, job.driving_file));
    for (const InputFile& file : inputs) {
      std::istringstream in(file.bytes);
      put_chunks(tx, job.id, "input", file.name, in);
    }
    notify(tx, "p3d_queue", job.id);
    notify(tx, "p3d_changes", job.id);
    tx.commit();
    return InsertOutcome::kInserted;
  });
}

std::optional<JobRecord> PostgresJobStore::get(const std::string& id) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    return first_record(q.exec_prepared("job_by_id", id));
  });
}

std::optional<JobRecord> PostgresJobStore::find_idempotent(const std::string& owner,
                                                           const std::string& key) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    return first_record(
        q.exec_params(select_jobs("WHERE owner = $1 AND idempotency_key = $2"), owner, key));
  });
}

std::vector<JobRecord> PostgresJobStore::list(const std::optional<std::string>& owner,
                                              const std::optional<JobState>& state, int limit,
                                              int64_t before) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    // Empty owner/state parameters mean "any".
    return to_records(q.exec_params(
        select_jobs("WHERE seq < $1 AND ($2 = '' OR owner = $3) AND ($4 = '' OR state = $4)"
                    " ORDER BY seq DESC LIMIT $5"),
        before > 0 ? before : INT64_MAX, owner ? std::string("y") : std::string(),
        owner.value_or(""), state ? std::string(job_state_name(*state)) : std::string(), limit));
  });
}

std::map<std::string, int64_t> PostgresJobStore::count_by_state() {
  return pool_->with([](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    std::map<std::string, int64_t> out;
    for (const auto& row : q.exec("SELECT state, COUNT(*) FROM jobs GROUP BY state")) {
      out[row[0].as<std::string>()] = row[1].as<int64_t>();
    }
    return out;
  });
}

int64_t PostgresJobStore::queue_position(const JobRecord& job) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    return q.exec_prepared("queue_position", job.seq)[0][0].as<int64_t>();
  });
}

void PostgresJobStore::check_writable() {
  pool_->with([](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    if (q.exec("SELECT pg_is_in_recovery()")[0][0].as<bool>()) {
      throw Error(ErrorCode::kUnavailable, "job store: the database is a read-only standby");
    }
  });
}

std::optional<JobRecord> PostgresJobStore::claim(const std::string& worker, int64_t lease_ms) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    auto job = first_record(tx.exec_params(
        std::string("UPDATE jobs SET state = 'running', attempts = attempts + 1,"
                    " started_ms = $2, stage = '', progress = 0, live = 'null',"
                    " cancel_requested = false,"
                    " worker = $1, lease_until = ") +
            kLeaseUntil +
            ", version = version + 1 WHERE id = (SELECT id FROM jobs WHERE state = 'queued'"
            " ORDER BY seq FOR UPDATE SKIP LOCKED LIMIT 1) RETURNING " +
            kColumns,
        worker, unix_ms_now(), lease_ms));
    if (job) {
      add_webhook(tx, *job, "start");
      notify(tx, "p3d_changes", job->id);
    }
    tx.commit();
    return job;
  });
}

bool PostgresJobStore::renew(const std::string& id, const std::string& worker, int64_t lease_ms,
                             bool* cancel_requested) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    const auto r = q.exec_params(std::string("UPDATE jobs SET lease_until = ") + kLeaseUntil +
                                     " WHERE id = $1 AND state = 'running' AND worker = $2"
                                     " RETURNING cancel_requested",
                                 id, worker, lease_ms);
    if (r.empty()) return false;
    *cancel_requested = r[0][0].as<bool>();
    return true;
  });
}

std::vector<ReclaimedJob> PostgresJobStore::reclaim(bool all, int max_attempts) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    std::vector<ReclaimedJob> out;
    const auto lapsed = tx.exec_params(
        "SELECT id, attempts, cancel_requested FROM jobs WHERE state = 'running' AND ($1 OR"
        " lease_until < clock_timestamp()) ORDER BY seq FOR UPDATE SKIP LOCKED",
        all);
    for (const auto& row : lapsed) {
      ReclaimedJob job{row[0].as<std::string>(), row[1].as<int>(), false};
      job.canceled = row[2].as<bool>();
      job.failed = !job.canceled && job.attempts >= max_attempts;
      if (job.canceled) {  // the client's DELETE was accepted: it must not run again
        tx.exec_params("DELETE FROM job_files WHERE job_id = $1", job.id);
        add_webhook(tx,
                    *first_record(tx.exec_params(
                        "UPDATE jobs SET state = 'canceled', worker = '', progress = 0,"
                        " finished_ms = $2, version = version + 1 WHERE id = $1 RETURNING " +
                            std::string(kColumns),
                        job.id, unix_ms_now())),
                    "completed");
      } else if (job.failed) {
        add_webhook(tx,
                    *first_record(tx.exec_params(
                        "UPDATE jobs SET state = 'failed', error_code = 'interrupted',"
                        " error_message = $2, worker = '', finished_ms = $3,"
                        " version = version + 1 WHERE id = $1 RETURNING " +
                            std::string(kColumns),
                        job.id, interrupted_message(job.attempts, max_attempts), unix_ms_now())),
                    "completed");
      } else {
        tx.exec_params(
            "UPDATE jobs SET state = 'queued', stage = '', progress = 0, live = 'null',"
            " started_ms = 0, worker = '', cancel_requested = false, version = version + 1"
            " WHERE id = $1",
            job.id);
        notify(tx, "p3d_queue", job.id);
      }
      tx.exec_params("DELETE FROM job_files WHERE job_id = $1 AND kind = 'live'", job.id);
      notify(tx, "p3d_changes", job.id);
      out.push_back(job);
    }
    tx.commit();
    return out;
  });
}

void PostgresJobStore::set_progress(const std::string& id, const std::string& stage,
                                    double progress, const json& live, bool new_output) {
  pool_->with([&](pqxx::connection& c) {
    if (new_output) {
      pqxx::work tx(c);
      const auto job = first_record(tx.exec_params(
          "UPDATE jobs SET stage = $2, progress = $3, live = $4, version = version + 1"
          " WHERE id = $1 AND state = 'running' RETURNING " +
              std::string(kColumns),
          id, stage, progress, live.dump()));
      if (job) {
        add_webhook(tx, *job, "output");
        notify(tx, "p3d_changes", id);
      }
      tx.commit();
      return;
    }
    pqxx::nontransaction q(c);
    q.exec_params(
        "WITH changed AS (UPDATE jobs SET stage = $2, progress = $3, live = $4,"
        " version = version + 1 WHERE id = $1 AND state = 'running' RETURNING id)"
        " SELECT pg_notify('p3d_changes', id) FROM changed",
        id, stage, progress, live.dump());
  });
}

void PostgresJobStore::release(const std::string& id, const std::string& worker) {
  pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    const auto r = tx.exec_params(
        "UPDATE jobs SET state = 'queued', attempts = attempts - 1, stage = '', progress = 0,"
        " live = 'null', started_ms = 0, worker = '', version = version + 1"
        " WHERE id = $1 AND state = 'running' AND worker = $2 RETURNING id",
        id, worker);
    if (!r.empty()) {
      tx.exec_params("DELETE FROM job_files WHERE job_id = $1 AND kind = 'live'", id);
      notify(tx, "p3d_queue", id);
      notify(tx, "p3d_changes", id);
    }
    tx.commit();
  });
  std::error_code ignored;
  fs::remove_all(scratch_dir(id), ignored);
}

bool PostgresJobStore::finish(const std::string& id, const std::string& worker, const Finish& f) {
  const fs::path work = scratch_dir(id) / "work";
  const bool held = pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    const auto mine = tx.exec_params(
        "SELECT 1 FROM jobs WHERE id = $1 AND state = 'running' AND worker = $2 FOR UPDATE", id,
        worker);
    if (mine.empty()) return false;
    tx.exec_params("DELETE FROM job_files WHERE job_id = $1 AND kind = 'live'", id);
    if (f.state == JobState::kSucceeded) {
      for (const ArtifactInfo& a : f.artifacts) {
        std::ifstream in(work / a.name, std::ios::binary);
        if (!in) throw Error(ErrorCode::kInternal, "cannot read " + a.name + " of the job");
        put_chunks(tx, id, "output", a.name, in);
      }
    } else if (f.state == JobState::kCanceled) {
      tx.exec_params("DELETE FROM job_files WHERE job_id = $1", id);
    }
    const auto finished = first_record(tx.exec_params(
        "UPDATE jobs SET state = $2, error_code = NULLIF($3, ''), error_message = NULLIF($4, ''),"
        " stage_seconds = $5, artifacts = $6, finished_ms = $7, worker = '', progress = $8,"
        " live = 'null', version = version + 1 WHERE id = $1 RETURNING " +
            std::string(kColumns),
        id, std::string(job_state_name(f.state)), f.error ? f.error->code : std::string(),
        f.error ? f.error->message : std::string(), f.stage_seconds.dump(),
        artifacts_to_json(f.artifacts).dump(), unix_ms_now(),
        f.state == JobState::kSucceeded ? 1.0 : 0.0));
    add_webhook(tx, *finished, "completed");
    notify(tx, "p3d_changes", id);
    tx.commit();
    return true;
  });
  std::error_code ignored;
  fs::remove_all(scratch_dir(id), ignored);
  return held;
}

CancelOutcome PostgresJobStore::cancel(const std::string& id) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    const auto r = tx.exec_params("SELECT state FROM jobs WHERE id = $1 FOR UPDATE", id);
    if (r.empty()) return CancelOutcome::kNotFound;
    const JobState state = parse_job_state(r[0][0].as<std::string>(), "state");
    CancelOutcome outcome;
    if (state == JobState::kQueued) {
      tx.exec_params("DELETE FROM job_files WHERE job_id = $1", id);
      add_webhook(
          tx,
          *first_record(tx.exec_params("UPDATE jobs SET state = 'canceled', finished_ms = $2,"
                                       " version = version + 1 WHERE id = $1 RETURNING " +
                                           std::string(kColumns),
                                       id, unix_ms_now())),
          "completed");
      outcome = CancelOutcome::kCanceled;
    } else if (state == JobState::kRunning) {
      tx.exec_params("UPDATE jobs SET cancel_requested = true, version = version + 1 WHERE id = $1",
                     id);
      notify(tx, "p3d_cancel", id);
      outcome = CancelOutcome::kCancelRequested;
    } else {
      tx.exec_params("DELETE FROM jobs WHERE id = $1", id);
      outcome = CancelOutcome::kDeleted;
    }
    notify(tx, "p3d_changes", id);
    tx.commit();
    return outcome;
  });
}

// A worker killed mid-job leaves the job's scratch folder behind, and the job goes on elsewhere
// (or ends): without this a worker restarted on the same data dir kept one job's inputs and
// work files per crash. Folders of jobs running now stay, as another worker on this machine may
// share the data dir.
void PostgresJobStore::remove_stale_scratch() {
  std::error_code error;
  std::vector<std::string> ids;
  for (const auto& entry : fs::directory_iterator(data_dir_ / "scratch", error)) {
    ids.push_back(entry.path().filename().string());
  }
  if (ids.empty()) return;
  const auto running = pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    std::set<std::string> out;
    // As many rows as jobs run at once anywhere: a few dozen at most.
    for (const auto& row : q.exec("SELECT id FROM jobs WHERE state = 'running'")) {
      out.insert(row[0].as<std::string>());
    }
    return out;
  });
  for (const std::string& id : ids) {
    if (!running.count(id)) fs::remove_all(scratch_dir(id), error);
  }
}

std::vector<std::string> PostgresJobStore::expire(int64_t before_ms) {
  remove_stale_scratch();
  return pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    std::vector<std::string> ids;
    if (!tx.exec_params("SELECT pg_try_advisory_xact_lock($1)", kJanitorLock)[0][0].as<bool>()) {
      return ids;  // another process is expiring jobs right now
    }
    for (const auto& row :
         tx.exec_params("DELETE FROM jobs WHERE state IN ('succeeded', 'failed', 'canceled')"
                        " AND finished_ms < $1 RETURNING id",
                        before_ms)) {
      ids.push_back(row[0].as<std::string>());
    }
    if (!ids.empty()) notify(tx, "p3d_changes", "");
    tx.exec_params("DELETE FROM webhook_deliveries WHERE state <> 'pending' AND settled_ms < $1",
                   before_ms);
    tx.commit();
    return ids;
  });
}

std::vector<WebhookDelivery> PostgresJobStore::claim_webhooks(const std::string& holder,
                                                              int64_t lease_ms, int max) {
  return pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    // SKIP LOCKED: replicas claiming at once take different rows and never wait on each other;
    // a row another replica has just leased fails the lease test once its claim commits.
    const auto rows = tx.exec_params(
        "UPDATE webhook_deliveries SET attempts = attempts + 1, holder = $1,"
        " lease_until = clock_timestamp() + $2 * interval '1 millisecond'"
        " WHERE seq IN (SELECT seq FROM webhook_deliveries d WHERE state = 'pending'"
        " AND due_at <= clock_timestamp()"
        " AND (lease_until IS NULL OR lease_until < clock_timestamp())"
        " AND NOT EXISTS (SELECT 1 FROM webhook_deliveries e WHERE e.job_id = d.job_id"
        " AND e.state = 'pending' AND e.seq < d.seq)"
        " ORDER BY seq LIMIT $3 FOR UPDATE SKIP LOCKED)"
        " RETURNING id, job_id, event, url, body, attempts, created_ms",
        holder, lease_ms, max);
    tx.commit();
    std::vector<WebhookDelivery> out;
    for (const auto& row : rows) {
      out.push_back({row[0].as<std::string>(), row[1].as<std::string>(), row[2].as<std::string>(),
                     row[3].as<std::string>(), row[4].as<std::string>(), row[5].as<int>(),
                     row[6].as<int64_t>()});
    }
    return out;
  });
}

void PostgresJobStore::settle_webhook(const std::string& id, const std::string& holder,
                                      const WebhookAttempt& a) {
  using Outcome = WebhookAttempt::Outcome;
  const std::string state = a.outcome == Outcome::kDelivered ? "delivered"
                            : a.outcome == Outcome::kFailed  ? "failed"
                                                             : "pending";
  pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    tx.exec_params(
        "UPDATE webhook_deliveries SET state = $3, settled_ms = $4, last_error = $5,"
        " due_at = clock_timestamp() + $6 * interval '1 millisecond', holder = '',"
        " lease_until = NULL WHERE id = $1 AND holder = $2",
        id, holder, state, a.outcome == Outcome::kRetry ? int64_t(0) : unix_ms_now(), a.error,
        a.retry_in_ms);
    // The job's next delivery may be due now, for any process.
    if (a.outcome != Outcome::kRetry) notify(tx, "p3d_webhooks", id);
    tx.commit();
  });
}

WorkPaths PostgresJobStore::prepare_work(const JobRecord& job) {
  const fs::path dir = scratch_dir(job.id);
  fs::remove_all(dir);
  fs::create_directories(dir / "input");
  fs::create_directories(dir / "work");
  pool_->with([&](pqxx::connection& c) {
    pqxx::nontransaction q(c);
    for (const std::string& name : {job.content_file, job.style_file, job.driving_file}) {
      if (name.empty()) continue;  // no driving video
      std::ofstream out(dir / "input" / name, std::ios::binary | std::ios::trunc);
      // One chunk per query: a large input never sits whole in memory.
      for (int chunk = 0;; ++chunk) {
        const auto r = q.exec_params(
            "SELECT data FROM job_files WHERE job_id = $1 AND kind = 'input' AND name = $2"
            " AND chunk = $3",
            job.id, name, chunk);
        if (r.empty()) {
          if (chunk == 0) throw Error(ErrorCode::kInternal, "input " + name + " is missing");
          break;
        }
        const pqxx::binarystring data(r[0][0]);
        out.write(reinterpret_cast<const char*>(data.data()), std::streamsize(data.size()));
      }
      if (!out.flush()) throw Error(ErrorCode::kInternal, "cannot write the job's " + name);
    }
  });
  return {dir / "input" / job.content_file, dir / "input" / job.style_file,
          job.driving_file.empty() ? fs::path() : dir / "input" / job.driving_file, dir / "work"};
}

void PostgresJobStore::publish_live_file(const std::string& id, const std::string& name) {
  std::ifstream in(scratch_dir(id) / "work" / name, std::ios::binary);
  if (!in) throw Error(ErrorCode::kInternal, "the job reported " + name + " but did not write it");
  pool_->with([&](pqxx::connection& c) {
    pqxx::work tx(c);
    tx.exec_params("DELETE FROM job_files WHERE job_id = $1 AND kind = 'live' AND name = $2", id,
                   name);
    put_chunks(tx, id, "live", name, in);
    tx.commit();
  });
}

int64_t PostgresJobStore::read_file(const std::string& id, FileKind kind, const std::string& name,
                                    int64_t offset, int64_t length,
                                    const std::function<bool(const char*, size_t)>& sink) {
  const std::string kind_name = kind == FileKind::kLive ? "live" : "output";
  return pool_->with([&](pqxx::connection& c) {
    // One snapshot, so a live picture replaced meanwhile is read whole, old or new.
    pqxx::work tx(c);
    const auto sizes = tx.exec_params(
        "SELECT COALESCE(SUM(length(data)), -1) FROM job_files WHERE job_id = $1 AND kind = $2"
        " AND name = $3",
        id, kind_name, name);
    const int64_t size = sizes[0][0].as<int64_t>();
    if (size < 0) {
      throw Error(ErrorCode::kNotFound, "job " + id + " has no file '" + name + "' any more");
    }
    int64_t chunk = offset / kChunkBytes, at = offset % kChunkBytes;
    length = std::min(length, size - offset);
    while (length > 0) {
      // substring is 1-based; it reads only the slice of an uncompressed value.
      const int64_t want = std::min(length, kChunkBytes - at);
      const auto r = tx.exec_params(
          "SELECT substring(data FROM $5 FOR $6) FROM job_files WHERE job_id = $1 AND"
          " kind = $2 AND name = $3 AND chunk = $4",
          id, kind_name, name, chunk, at + 1, want);
      if (r.empty()) break;
      const pqxx::binarystring data(r[0][0]);
      if (data.size() == 0 || !sink(reinterpret_cast<const char*>(data.data()), data.size())) {
        break;
      }
      length -= int64_t(data.size());
      ++chunk;
      at = 0;
    }
    tx.commit();
    return size;
  });
}

}  // namespace p3d::server
