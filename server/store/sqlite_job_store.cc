#include "server/store/sqlite_job_store.h"

#include <sqlite3.h>

#include <algorithm>
#include <fstream>
#include <variant>

#include "proto/error.h"

namespace p3d::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Value = std::variant<std::nullptr_t, int64_t, double, std::string>;

[[noreturn]] void fail(sqlite3* db, const std::string& what) {
  throw Error(ErrorCode::kInternal, "job store: " + what + ": " + sqlite3_errmsg(db));
}

constexpr const char* kColumns =
    "seq, id, owner, idempotency_key, state, stage, params, content_file, style_file, attempts, "
    "error_code, error_message, stage_seconds, artifacts, created_ms, started_ms, finished_ms, "
    "progress, version, cancel_requested, worker, live, kind, parent, driving_file";

// The schema, one step per release that changed it; applied in order and recorded in
// schema_migrations, so a database of any earlier release is upgraded when opened. A database
// from before the table existed has step 1 already (it is written to be a no-op there).
const char* const kMigrations[] = {
    // 1: jobs, their idempotency keys and the queue order.
    "CREATE TABLE IF NOT EXISTS jobs ("
    " seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, owner TEXT NOT NULL,"
    " idempotency_key TEXT, state TEXT NOT NULL, stage TEXT NOT NULL DEFAULT '',"
    " params TEXT NOT NULL, content_file TEXT NOT NULL, style_file TEXT NOT NULL,"
    " attempts INTEGER NOT NULL DEFAULT 0, error_code TEXT, error_message TEXT,"
    " stage_seconds TEXT NOT NULL DEFAULT '{}', artifacts TEXT NOT NULL DEFAULT '[]',"
    " created_ms INTEGER NOT NULL, started_ms INTEGER NOT NULL DEFAULT 0,"
    " finished_ms INTEGER NOT NULL DEFAULT 0);"
    "CREATE UNIQUE INDEX IF NOT EXISTS jobs_idempotency ON jobs(owner, idempotency_key)"
    " WHERE idempotency_key IS NOT NULL;"
    "CREATE INDEX IF NOT EXISTS jobs_state ON jobs(state, seq);",
    // 2: progress, versions (event ids), cancel requests and worker leases.
    "ALTER TABLE jobs ADD COLUMN progress REAL NOT NULL DEFAULT 0;"
    "ALTER TABLE jobs ADD COLUMN version INTEGER NOT NULL DEFAULT 1;"
    "ALTER TABLE jobs ADD COLUMN cancel_requested INTEGER NOT NULL DEFAULT 0;"
    "ALTER TABLE jobs ADD COLUMN worker TEXT NOT NULL DEFAULT '';"
    "ALTER TABLE jobs ADD COLUMN lease_until_ms INTEGER NOT NULL DEFAULT 0;"
    "ALTER TABLE jobs ADD COLUMN live TEXT NOT NULL DEFAULT 'null';",
    // 3: the webhook outbox. No foreign key: a delivery outlives its job when retention deletes
    // the job before a slow receiver has taken it.
    "CREATE TABLE webhook_deliveries ("
    " seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT NULL UNIQUE, job_id TEXT NOT NULL,"
    " event TEXT NOT NULL, url TEXT NOT NULL, body TEXT NOT NULL,"
    " state TEXT NOT NULL DEFAULT 'pending', attempts INTEGER NOT NULL DEFAULT 0,"
    " due_ms INTEGER NOT NULL, holder TEXT NOT NULL DEFAULT '',"
    " lease_until_ms INTEGER NOT NULL DEFAULT 0, last_error TEXT NOT NULL DEFAULT '',"
    " created_ms INTEGER NOT NULL, settled_ms INTEGER NOT NULL DEFAULT 0);"
    "CREATE INDEX webhook_deliveries_pending ON webhook_deliveries(job_id, seq)"
    " WHERE state = 'pending';"
    "CREATE INDEX webhook_deliveries_settled ON webhook_deliveries(settled_ms)"
    " WHERE state <> 'pending';",
    // 4: driving videos and animation jobs (an older job is a stylization without a video).
    "ALTER TABLE jobs ADD COLUMN kind TEXT NOT NULL DEFAULT 'stylize';"
    "ALTER TABLE jobs ADD COLUMN parent TEXT NOT NULL DEFAULT '';"
    "ALTER TABLE jobs ADD COLUMN driving_file TEXT NOT NULL DEFAULT '';",
};

// A prepared statement with positional binds; finalised on scope exit.
class Statement {
 public:
  Statement(sqlite3* db, const std::string& sql, const std::vector<Value>& binds) : db_(db) {
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt_, nullptr) != SQLITE_OK) fail(db, sql);
    for (size_t i = 0; i < binds.size(); ++i) {
      const int at = int(i + 1);
      if (const auto* s = std::get_if<std::string>(&binds[i])) {
        sqlite3_bind_text(stmt_, at, s->data(), int(s->size()), SQLITE_TRANSIENT);
      } else if (const auto* n = std::get_if<int64_t>(&binds[i])) {
        sqlite3_bind_int64(stmt_, at, *n);
      } else if (const auto* d = std::get_if<double>(&binds[i])) {
        sqlite3_bind_double(stmt_, at, *d);
      } else {
        sqlite3_bind_null(stmt_, at);
      }
    }
  }
  ~Statement() { sqlite3_finalize(stmt_); }
  // True while a row is available.
  bool step() {
    const int rc = sqlite3_step(stmt_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail(db_, "step");
  }
  int64_t integer(int col) { return sqlite3_column_int64(stmt_, col); }
  std::string text(int col) {
    const auto* p = sqlite3_column_text(stmt_, col);
    return p ? std::string(reinterpret_cast<const char*>(p),
                           size_t(sqlite3_column_bytes(stmt_, col)))
             : std::string();
  }
  bool is_null(int col) { return sqlite3_column_type(stmt_, col) == SQLITE_NULL; }

  JobRecord record() {
    JobRecord r;
    r.seq = integer(0);
    r.id = text(1);
    r.owner = text(2);
    r.idempotency_key = text(3);
    r.state = parse_job_state(text(4), "state");
    r.stage = text(5);
    r.params = json::parse(text(6));
    r.content_file = text(7);
    r.style_file = text(8);
    r.attempts = int(integer(9));
    if (!is_null(10)) r.error = JobFailure{text(10), text(11)};
    r.stage_seconds = json::parse(text(12));
    r.artifacts = artifacts_from_json(json::parse(text(13)));
    r.created_ms = integer(14);
    r.started_ms = integer(15);
    r.finished_ms = integer(16);
    r.progress = sqlite3_column_double(stmt_, 17);
    r.version = integer(18);
    r.cancel_requested = integer(19) != 0;
    r.worker = text(20);
    r.live = json::parse(text(21));
    r.kind = text(22);
    r.parent = text(23);
    r.driving_file = text(24);
    return r;
  }

 private:
  sqlite3* db_;
  sqlite3_stmt* stmt_ = nullptr;
};

void exec(sqlite3* db, const std::string& sql) {
  char* message = nullptr;
  if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &message) != SQLITE_OK) {
    const std::string text = message ? message : "unknown error";
    sqlite3_free(message);
    throw Error(ErrorCode::kInternal, "job store: " + sql.substr(0, 80) + ": " + text);
  }
}

void run(sqlite3* db, const std::string& sql, const std::vector<Value>& binds) {
  Statement(db, sql, binds).step();
}

std::vector<JobRecord> query(sqlite3* db, const std::string& where,
                             const std::vector<Value>& binds) {
  Statement st(db, std::string("SELECT ") + kColumns + " FROM jobs " + where, binds);
  std::vector<JobRecord> out;
  while (st.step()) out.push_back(st.record());
  return out;
}

std::optional<JobRecord> query_one(sqlite3* db, const std::string& where,
                                   const std::vector<Value>& binds) {
  auto found = query(db, where + " LIMIT 1", binds);
  if (found.empty()) return std::nullopt;
  return found.front();
}

// BEGIN IMMEDIATE on the writer connection; rolled back unless committed (an exception, or an
// early return that changed nothing).
class Transaction {
 public:
  explicit Transaction(sqlite3* db) : db_(db) { exec(db_, "BEGIN IMMEDIATE"); }
  ~Transaction() {
    if (db_) sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
  }
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;
  void commit() {
    exec(db_, "COMMIT");
    db_ = nullptr;
  }

 private:
  sqlite3* db_;
};

// Adds the outbox row of `event` when the job's webhook asks for it; true when it did. Called
// inside the transaction of the change.
bool add_webhook(sqlite3* db, const JobRecord& job, const std::string& event) {
  const std::optional<WebhookDelivery> d = webhook_delivery(job, event);
  if (!d) return false;
  run(db,
      "INSERT INTO webhook_deliveries (id, job_id, event, url, body, due_ms, created_ms)"
      " VALUES (?, ?, ?, ?, ?, ?, ?)",
      {d->id, d->job_id, d->event, d->url, d->body, d->created_ms, d->created_ms});
  return true;
}

Value text_or_null(const std::optional<std::string>& text) {
  return text ? Value(*text) : Value(nullptr);
}

std::string state_name(JobState state) {
  return job_state_name(state);
}

// Opens the database file with `flags`; waits up to 5 s for another connection's lock.
sqlite3* open_database(const fs::path& file, int flags) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(file.c_str(), &db, flags, nullptr) != SQLITE_OK) {
    const std::string message = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    throw Error(ErrorCode::kInternal, "job store: cannot open " + file.string() + ": " + message);
  }
  sqlite3_busy_timeout(db, 5000);
  return db;
}

}  // namespace

SqliteJobStore::SqliteJobStore(const fs::path& data_dir) : data_dir_(data_dir) {
  fs::create_directories(data_dir_ / "jobs");
  db_ = open_database(data_dir_ / "jobs.db", SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
  // WAL + NORMAL: a committed transaction survives a killed process (not only a clean exit).
  exec(db_, "PRAGMA journal_mode=WAL");
  exec(db_, "PRAGMA synchronous=NORMAL");
  migrate();
  // A first read opens each reader's WAL file too, so every descriptor they hold is open now.
  for (size_t i = 0; i < kReaders; ++i) {
    readers_.push_back(open_database(data_dir_ / "jobs.db", SQLITE_OPEN_READONLY));
    exec(readers_.back(), "SELECT COUNT(*) FROM jobs");
  }
  idle_readers_ = readers_;
  // Folders of submissions that died before their job was stored.
  for (const auto& entry : fs::directory_iterator(data_dir_ / "jobs")) {
    if (!get(entry.path().filename().string())) {
      std::error_code ignored;
      fs::remove_all(entry.path(), ignored);
    }
  }
}

SqliteJobStore::~SqliteJobStore() {
  for (sqlite3* reader : readers_) sqlite3_close(reader);
  sqlite3_close(db_);
}

// Runs fn(connection) on an idle read-only connection, waiting for one when all are busy. A
// statement on it is its own read transaction, so it sees every write committed before it
// started. The pool is fixed: opening readers on demand held two descriptors (database and WAL)
// per reader a burst had ever needed, and closing the extra ones churned their page caches.
template <typename Fn>
auto SqliteJobStore::with_reader(Fn&& fn) {
  sqlite3* reader = nullptr;
  {
    std::unique_lock<std::mutex> lock(readers_mutex_);
    if (idle_readers_.empty()) {
      peak_waiting_ = std::max(peak_waiting_, ++waiting_);
      reader_free_.wait(lock, [this] { return !idle_readers_.empty(); });
      --waiting_;
    }
    reader = idle_readers_.back();
    idle_readers_.pop_back();
  }
  struct GiveBack {
    SqliteJobStore& store;
    sqlite3* reader;
    ~GiveBack() {
      {
        std::lock_guard<std::mutex> lock(store.readers_mutex_);
        store.idle_readers_.push_back(reader);
      }
      store.reader_free_.notify_one();
    }
  } give_back{*this, reader};
  return fn(reader);
}

SqliteJobStore::ReaderCounts SqliteJobStore::reader_counts() {
  std::lock_guard<std::mutex> lock(readers_mutex_);
  return {readers_.size(), idle_readers_.size(), peak_waiting_};
}

void SqliteJobStore::migrate() {
  exec(db_,
       "CREATE TABLE IF NOT EXISTS schema_migrations (version INTEGER PRIMARY KEY,"
       " applied_ms INTEGER NOT NULL)");
  const int current = schema_version();
  const int latest = int(std::size(kMigrations));
  for (int version = current + 1; version <= latest; ++version) {
    exec(db_, "BEGIN IMMEDIATE");
    try {
      // A database of the first release has jobs but no migrations table.
      const bool old_jobs_table = version == 1 && [&] {
        Statement st(db_, "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'jobs'", {});
        return st.step();
      }();
      if (!old_jobs_table) exec(db_, kMigrations[version - 1]);
      run(db_, "INSERT INTO schema_migrations (version, applied_ms) VALUES (?, ?)",
          {int64_t(version), unix_ms_now()});
      exec(db_, "COMMIT");
    } catch (...) {
      exec(db_, "ROLLBACK");
      throw;
    }
  }
}

int SqliteJobStore::schema_version() {
  Statement st(db_, "SELECT COALESCE(MAX(version), 0) FROM schema_migrations", {});
  st.step();
  return int(st.integer(0));
}

fs::path SqliteJobStore::job_dir(const std::string& id) const {
  return data_dir_ / "jobs" / id;
}

void SqliteJobStore::remove_job_files(const std::string& id) {
  std::error_code ignored;
  fs::remove_all(job_dir(id), ignored);
}

InsertOutcome SqliteJobStore::insert(JobRecord& job, const std::vector<InputFile>& inputs,
                                     int max_queued) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!job.idempotency_key.empty()) {
      if (auto existing = query_one(db_, "WHERE owner = ? AND idempotency_key = ?",
                                    {job.owner, job.idempotency_key})) {
        job = *existing;
        return InsertOutcome::kDuplicate;
      }
    }
    Statement count(db_, "SELECT COUNT(*) FROM jobs WHERE state = 'queued'", {});
    count.step();
    if (count.integer(0) >= max_queued) return InsertOutcome::kQueueFull;
    try {
      const fs::path input = job_dir(job.id) / "input";
      fs::create_directories(input);
      for (const InputFile& file : inputs) write_file_atomic(input / file.name, file.bytes);
      run(db_,
          "INSERT INTO jobs (id, owner, idempotency_key, state, params, content_file,"
          " style_file, created_ms, version, kind, parent, driving_file)"
          " VALUES (?, ?, ?, 'queued', ?, ?, ?, ?, 1, ?, ?, ?)",
          {job.id, job.owner,
           job.idempotency_key.empty() ? Value(nullptr) : Value(job.idempotency_key),
           job.params.dump(), job.content_file, job.style_file, job.created_ms, job.kind,
           job.parent, job.driving_file});
    } catch (...) {
      remove_job_files(job.id);
      throw;
    }
    auto stored = query_one(db_, "WHERE id = ?", {job.id});
    if (!stored) throw Error(ErrorCode::kInternal, "job store: insert of " + job.id + " lost");
    job = *stored;
  }
  changes_.bump();
  work_.bump();
  return InsertOutcome::kInserted;
}

std::optional<JobRecord> SqliteJobStore::get(const std::string& id) {
  return with_reader([&](sqlite3* db) { return query_one(db, "WHERE id = ?", {id}); });
}

std::optional<JobRecord> SqliteJobStore::find_idempotent(const std::string& owner,
                                                         const std::string& key) {
  return with_reader([&](sqlite3* db) {
    return query_one(db, "WHERE owner = ? AND idempotency_key = ?", {owner, key});
  });
}

std::vector<JobRecord> SqliteJobStore::list(const std::optional<std::string>& owner,
                                            const std::optional<JobState>& state, int limit,
                                            int64_t before) {
  std::string where = "WHERE seq < ?";
  std::vector<Value> binds = {before > 0 ? before : INT64_MAX};
  if (owner) where += " AND owner = ?", binds.push_back(*owner);
  if (state) where += " AND state = ?", binds.push_back(state_name(*state));
  return with_reader([&](sqlite3* db) {
    return query(db, where + " ORDER BY seq DESC LIMIT " + std::to_string(limit), binds);
  });
}

std::map<std::string, int64_t> SqliteJobStore::count_by_state() {
  return with_reader([](sqlite3* db) {
    Statement st(db, "SELECT state, COUNT(*) FROM jobs GROUP BY state", {});
    std::map<std::string, int64_t> out;
    while (st.step()) out[st.text(0)] = st.integer(1);
    return out;
  });
}

int64_t SqliteJobStore::queue_position(const JobRecord& job) {
  return with_reader([&](sqlite3* db) {
    Statement st(db, "SELECT COUNT(*) FROM jobs WHERE state = 'queued' AND seq < ?", {job.seq});
    st.step();
    return st.integer(0);
  });
}

void SqliteJobStore::check_writable() {
  std::lock_guard<std::mutex> lock(mutex_);
  exec(db_, "BEGIN IMMEDIATE");
  exec(db_, "ROLLBACK");
}

std::optional<JobRecord> SqliteJobStore::claim(const std::string& worker, int64_t lease_ms) {
  std::optional<JobRecord> job;
  bool webhook = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Transaction tx(db_);
    job = query_one(db_, "WHERE state = 'queued' ORDER BY seq", {});
    if (!job) return std::nullopt;
    const int64_t now = unix_ms_now();
    run(db_,
        "UPDATE jobs SET state = 'running', attempts = attempts + 1, started_ms = ?,"
        " stage = '', progress = 0, live = 'null', cancel_requested = 0, worker = ?,"
        " lease_until_ms = ?,"
        " version = version + 1 WHERE id = ?",
        {now, worker, now + lease_ms, job->id});
    job = query_one(db_, "WHERE id = ?", {job->id});
    webhook = add_webhook(db_, *job, "start");
    tx.commit();
  }
  changes_.bump();
  if (webhook) webhooks_.bump();
  return job;
}

bool SqliteJobStore::renew(const std::string& id, const std::string& worker, int64_t lease_ms,
                           bool* cancel_requested) {
  std::lock_guard<std::mutex> lock(mutex_);
  run(db_, "UPDATE jobs SET lease_until_ms = ? WHERE id = ? AND state = 'running' AND worker = ?",
      {unix_ms_now() + lease_ms, id, worker});
  if (sqlite3_changes(db_) == 0) return false;
  Statement st(db_, "SELECT cancel_requested FROM jobs WHERE id = ?", {id});
  *cancel_requested = st.step() && st.integer(0) != 0;
  return true;
}

std::vector<ReclaimedJob> SqliteJobStore::reclaim(bool all, int max_attempts) {
  std::vector<ReclaimedJob> out;
  bool webhook = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Transaction tx(db_);
    if (all) {
      run(db_,
          "UPDATE webhook_deliveries SET holder = '', lease_until_ms = 0"
          " WHERE state = 'pending' AND holder <> ''",
          {});
    }
    const auto lapsed = all ? query(db_, "WHERE state = 'running' ORDER BY seq", {})
                            : query(db_,
                                    "WHERE state = 'running' AND lease_until_ms < ?"
                                    " ORDER BY seq",
                                    {unix_ms_now()});
    for (const JobRecord& job : lapsed) {
      std::error_code ignored;
      fs::remove_all(job_dir(job.id) / "work", ignored);
      const bool failed = !job.cancel_requested && job.attempts >= max_attempts;
      if (job.cancel_requested) {  // the client's DELETE was accepted: it must not run again
        remove_job_files(job.id);
        run(db_,
            "UPDATE jobs SET state = 'canceled', worker = '', progress = 0, finished_ms = ?,"
            " version = version + 1 WHERE id = ?",
            {unix_ms_now(), job.id});
      } else if (failed) {
        run(db_,
            "UPDATE jobs SET state = 'failed', error_code = 'interrupted', error_message = ?,"
            " worker = '', finished_ms = ?, version = version + 1 WHERE id = ?",
            {interrupted_message(job.attempts, max_attempts), unix_ms_now(), job.id});
      } else {
        run(db_,
            "UPDATE jobs SET state = 'queued', stage = '', progress = 0, live = 'null',"
            " started_ms = 0, worker = '', cancel_requested = 0, version = version + 1"
            " WHERE id = ?",
            {job.id});
      }
      if (failed || job.cancel_requested) {
        webhook |= add_webhook(db_, *query_one(db_, "WHERE id = ?", {job.id}), "completed");
      }
      out.push_back({job.id, job.attempts, failed, job.cancel_requested});
    }
    tx.commit();
  }
  if (!out.empty()) changes_.bump(), work_.bump();
  if (webhook) webhooks_.bump();
  return out;
}

void SqliteJobStore::set_progress(const std::string& id, const std::string& stage, double progress,
                                  const json& live, bool new_output) {
  bool webhook = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Transaction tx(db_);
    run(db_,
        "UPDATE jobs SET stage = ?, progress = ?, live = ?, version = version + 1"
        " WHERE id = ? AND state = 'running'",
        {stage, progress, live.dump(), id});
    if (new_output && sqlite3_changes(db_) > 0) {
      webhook = add_webhook(db_, *query_one(db_, "WHERE id = ?", {id}), "output");
    }
    tx.commit();
  }
  changes_.bump();
  if (webhook) webhooks_.bump();
}

void SqliteJobStore::release(const std::string& id, const std::string& worker) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    std::error_code ignored;
    fs::remove_all(job_dir(id) / "work", ignored);
    run(db_,
        "UPDATE jobs SET state = 'queued', attempts = attempts - 1, stage = '', progress = 0,"
        " live = 'null', started_ms = 0, worker = '', version = version + 1"
        " WHERE id = ? AND state = 'running' AND worker = ?",
        {id, worker});
  }
  changes_.bump();
  work_.bump();
}

bool SqliteJobStore::finish(const std::string& id, const std::string& worker, const Finish& f) {
  bool webhook = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Transaction tx(db_);
    if (!query_one(db_, "WHERE id = ? AND state = 'running' AND worker = ?", {id, worker})) {
      return false;
    }
    std::error_code ignored;
    const fs::path work = job_dir(id) / "work";
    if (f.state == JobState::kSucceeded) {
      // One rename publishes every artifact at once.
      const fs::path output = job_dir(id) / "output";
      fs::remove_all(output, ignored);
      fs::rename(work, output);
    } else if (f.state == JobState::kCanceled) {
      remove_job_files(id);
    } else {
      fs::remove_all(work, ignored);
    }
    run(db_,
        "UPDATE jobs SET state = ?, error_code = ?, error_message = ?, stage_seconds = ?,"
        " artifacts = ?, finished_ms = ?, worker = '', progress = ?, live = 'null',"
        " version = version + 1"
        " WHERE id = ?",
        {state_name(f.state), text_or_null(f.error ? std::optional(f.error->code) : std::nullopt),
         text_or_null(f.error ? std::optional(f.error->message) : std::nullopt),
         f.stage_seconds.dump(), artifacts_to_json(f.artifacts).dump(), unix_ms_now(),
         f.state == JobState::kSucceeded ? 1.0 : 0.0, id});
    webhook = add_webhook(db_, *query_one(db_, "WHERE id = ?", {id}), "completed");
    tx.commit();
  }
  changes_.bump();
  if (webhook) webhooks_.bump();
  return true;
}

CancelOutcome SqliteJobStore::cancel(const std::string& id) {
  CancelOutcome outcome;
  bool webhook = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Transaction tx(db_);
    const auto job = query_one(db_, "WHERE id = ?", {id});
    if (!job) return CancelOutcome::kNotFound;
    if (job->state == JobState::kQueued) {
      remove_job_files(id);
      run(db_,
          "UPDATE jobs SET state = 'canceled', finished_ms = ?, version = version + 1"
          " WHERE id = ?",
          {unix_ms_now(), id});
      webhook = add_webhook(db_, *query_one(db_, "WHERE id = ?", {id}), "completed");
      outcome = CancelOutcome::kCanceled;
    } else if (job->state == JobState::kRunning) {
      run(db_, "UPDATE jobs SET cancel_requested = 1, version = version + 1 WHERE id = ?", {id});
      outcome = CancelOutcome::kCancelRequested;
    } else {
      remove_job_files(id);
      run(db_, "DELETE FROM jobs WHERE id = ?", {id});
      outcome = CancelOutcome::kDeleted;
    }
    tx.commit();
  }
  changes_.bump();
  if (webhook) webhooks_.bump();
  if (outcome == CancelOutcome::kCancelRequested) cancel_requested(id);
  return outcome;
}

std::vector<std::string> SqliteJobStore::expire(int64_t before_ms) {
  std::vector<std::string> ids;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    Statement st(db_,
                 "SELECT id FROM jobs WHERE state IN ('succeeded', 'failed', 'canceled')"
                 " AND finished_ms < ?",
                 {before_ms});
    while (st.step()) ids.push_back(st.text(0));
    for (const std::string& id : ids) {
      remove_job_files(id);
      run(db_, "DELETE FROM jobs WHERE id = ?", {id});
    }
    run(db_, "DELETE FROM webhook_deliveries WHERE state <> 'pending' AND settled_ms < ?",
        {before_ms});
  }
  if (!ids.empty()) changes_.bump();
  return ids;
}

std::vector<WebhookDelivery> SqliteJobStore::claim_webhooks(const std::string& holder,
                                                            int64_t lease_ms, int max) {
  std::vector<WebhookDelivery> out;
  std::lock_guard<std::mutex> lock(mutex_);
  Transaction tx(db_);
  const int64_t now = unix_ms_now();
  std::vector<int64_t> seqs;
  {
    Statement st(db_,
                 "SELECT seq, id, job_id, event, url, body, attempts, created_ms"
                 " FROM webhook_deliveries d WHERE state = 'pending' AND due_ms <= ?1"
                 " AND lease_until_ms < ?1 AND NOT EXISTS (SELECT 1 FROM webhook_deliveries e"
                 " WHERE e.job_id = d.job_id AND e.state = 'pending' AND e.seq < d.seq)"
                 " ORDER BY seq LIMIT ?2",
                 {now, int64_t(max)});
    while (st.step()) {
      seqs.push_back(st.integer(0));
      out.push_back({st.text(1), st.text(2), st.text(3), st.text(4), st.text(5),
                     int(st.integer(6)) + 1, st.integer(7)});
    }
  }
  for (const int64_t seq : seqs) {
    run(db_,
        "UPDATE webhook_deliveries SET attempts = attempts + 1, holder = ?, lease_until_ms = ?"
        " WHERE seq = ?",
        {holder, now + lease_ms, seq});
  }
  tx.commit();
  return out;
}

void SqliteJobStore::settle_webhook(const std::string& id, const std::string& holder,
                                    const WebhookAttempt& a) {
  using Outcome = WebhookAttempt::Outcome;
  const int64_t now = unix_ms_now();
  const std::string state = a.outcome == Outcome::kDelivered ? "delivered"
                            : a.outcome == Outcome::kFailed  ? "failed"
                                                             : "pending";
  {
    std::lock_guard<std::mutex> lock(mutex_);
    run(db_,
        "UPDATE webhook_deliveries SET state = ?, due_ms = ?, settled_ms = ?, last_error = ?,"
        " holder = '', lease_until_ms = 0 WHERE id = ? AND holder = ?",
        {state, now + a.retry_in_ms, a.outcome == Outcome::kRetry ? int64_t(0) : now, a.error, id,
         holder});
  }
  // The job's next delivery may be due now.
  if (a.outcome != Outcome::kRetry) webhooks_.bump();
}

WorkPaths SqliteJobStore::prepare_work(const JobRecord& job) {
  const fs::path dir = job_dir(job.id);
  fs::remove_all(dir / "work");
  fs::create_directories(dir / "work");
  return {dir / "input" / job.content_file, dir / "input" / job.style_file,
          job.driving_file.empty() ? fs::path() : dir / "input" / job.driving_file, dir / "work"};
}

void SqliteJobStore::publish_live_file(const std::string&, const std::string&) {
  // Nothing to do: the one process that runs jobs serves them, from the work dir.
}

int64_t SqliteJobStore::read_file(const std::string& id, FileKind kind, const std::string& name,
                                  int64_t offset, int64_t length,
                                  const std::function<bool(const char*, size_t)>& sink) {
  // `name` is one of the job's table or of the pipeline's report, never the request's own.
  fs::path path = job_dir(id) / "output" / name;
  if (kind == FileKind::kLive) {
    // A job that has just ended has moved its work dir to output/.
    const fs::path work = job_dir(id) / "work" / name;
    if (fs::exists(work)) path = work;
  }
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) {
    throw Error(ErrorCode::kNotFound, "job " + id + " has no file '" + name + "' any more");
  }
  const int64_t size = int64_t(in.tellg());
  if (!in.seekg(std::min(offset, size))) {
    throw Error(ErrorCode::kNotFound, "job " + id + " has no file '" + name + "' any more");
  }
  std::string buffer(size_t(std::clamp<int64_t>(length, 0, 1 << 16)), '\0');
  while (length > 0 && in) {
    in.read(buffer.data(), std::streamsize(std::min<int64_t>(length, int64_t(buffer.size()))));
    const auto got = in.gcount();
    if (got <= 0 || !sink(buffer.data(), size_t(got))) break;
    length -= got;
  }
  return size;
}

}  // namespace p3d::server
