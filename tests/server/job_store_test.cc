// The two JobStore implementations against the interface's promises, the PostgreSQL one on a
// real server (the ctest fixture "postgres"), several store objects on one database standing in
// for processes on different hosts: schema migrations, admission and idempotency across
// replicas, claims that never hand one job out twice (16 workers), leases that lapse, cancels,
// change notifications and files that travel between them, and one janitor at a time; and the
// Kubernetes autoscaler's query (deploy/k8s/worker-autoscaling.yaml) on jobs in every state.

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <chrono>
#include <fstream>
#include <mutex>
#include <random>
#include <regex>
#include <set>
#include <thread>

#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>
#include <pqxx/pqxx>

#include "proto/error.h"
#include "server/job_runner.h"
#include "server/metrics.h"
#include "server/store/postgres_job_store.h"
#include "server/store/sqlite_job_store.h"
#include "tests/server/fake_job.h"
#include "tests/support/test_postgres.h"

namespace p3d::server {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

struct TempDir {
  fs::path path = fs::temp_directory_path() / ("p3d-store-" + std::to_string(getpid()) + "-" +
                                               std::to_string(std::random_device{}()));
  TempDir() { fs::create_directories(path); }
  ~TempDir() {
    std::error_code ignored;
    fs::remove_all(path, ignored);
  }
};

JobRecord new_job(const std::string& id, const std::string& key = "") {
  JobRecord job;
  job.id = id;
  job.owner = "owner";
  job.idempotency_key = key;
  job.params = {{"preset", "fast"}};
  job.content_file = "content.png";
  job.style_file = "style.png";
  job.created_ms = unix_ms_now();
  return job;
}

const std::vector<InputFile> kInputs = {{"content.png", "content bytes"},
                                        {"style.png", "style bytes"}};

std::string random_bytes(size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::string out(n, '\0');
  for (char& c : out) c = char(rng() & 0xff);
  return out;
}

std::string read_all(JobStore& store, const std::string& id, const std::string& name,
                     int64_t offset, int64_t length) {
  std::string out;
  store.read_file(id, JobStore::FileKind::kArtifact, name, offset, length,
                  [&](const char* data, size_t size) {
                    out.append(data, size);
                    return true;
                  });
  return out;
}

// Runs `fn` until it returns true or `timeout` passes.
template <typename Fn>
bool eventually(Fn fn, milliseconds timeout = milliseconds(10000)) {
  const auto until = Clock::now() + timeout;
  while (Clock::now() < until) {
    if (fn()) return true;
    std::this_thread::sleep_for(milliseconds(20));
  }
  return fn();
}

JobRecord webhook_job(const std::string& id, const nlohmann::json& events) {
  JobRecord job = new_job(id);
  job.params = {{"webhook", "http://127.0.0.1:9/hook"}, {"webhook_events_filter", events}};
  return job;
}

// The outbox of `a` and `b` (two processes of one store, or the same embedded store twice): a
// delivery per event the filter asks for, written by the change itself; a job's deliveries one
// at a time in order; a claimed one held by its claimer until settled or its lease lapses.
void exercise_webhook_outbox(JobStore& a, JobStore& b) {
  JobRecord job = webhook_job("job-hook", {"start", "output", "completed"});
  ASSERT_EQ(a.insert(job, kInputs, 8), InsertOutcome::kInserted);
  EXPECT_TRUE(a.claim_webhooks("A", 60000, 10).empty()) << "a queued job reports nothing";
  const uint64_t seen = b.webhooks().count();
  const auto claimed = a.claim("worker", 60000);
  ASSERT_TRUE(claimed);
  a.prepare_work(*claimed);
  EXPECT_TRUE(eventually([&] { return b.webhooks().count() != seen; })) << "b hears of it";
  auto start = b.claim_webhooks("B", 60000, 10);
  ASSERT_EQ(start.size(), 1u);
  EXPECT_EQ(start[0].event, "start");
  EXPECT_EQ(start[0].attempts, 1);
  EXPECT_EQ(start[0].url, "http://127.0.0.1:9/hook");
  EXPECT_EQ(nlohmann::json::parse(start[0].body)["state"], "running");
  EXPECT_TRUE(a.claim_webhooks("A", 60000, 10).empty()) << "held by B";
  a.set_progress("job-hook", "texture", 0.5, nlohmann::json{{"pictures_written", 1}}, false);
  a.set_progress("job-hook", "texture", 0.6, nlohmann::json{{"pictures_written", 2}}, true);
  EXPECT_TRUE(a.claim_webhooks("A", 60000, 10).empty()) << "output waits for start";
  b.settle_webhook(start[0].id, "B", {WebhookAttempt::Outcome::kRetry, 0, "HTTP 500"});
  auto again = a.claim_webhooks("A", 60000, 10);
  ASSERT_EQ(again.size(), 1u) << "start again, still before output";
  EXPECT_EQ(again[0].id, start[0].id);
  EXPECT_EQ(again[0].attempts, 2);
  a.settle_webhook(again[0].id, "A", {WebhookAttempt::Outcome::kDelivered, 0, ""});
  Finish done;
  ASSERT_TRUE(a.finish("job-hook", "worker", done));
  auto output = b.claim_webhooks("B", 1, 10);  // a lease of 1 ms: it lapses at once
  ASSERT_EQ(output.size(), 1u);
  EXPECT_EQ(output[0].event, "output");
  EXPECT_EQ(nlohmann::json::parse(output[0].body)["live"]["pictures_written"], 2);
  std::this_thread::sleep_for(milliseconds(20));
  auto taken_over = a.claim_webhooks("A", 60000, 10);
  ASSERT_EQ(taken_over.size(), 1u) << "B's lease lapsed";
  EXPECT_EQ(taken_over[0].id, output[0].id);
  b.settle_webhook(output[0].id, "B", {WebhookAttempt::Outcome::kDelivered, 0, ""});
  EXPECT_TRUE(b.claim_webhooks("B", 60000, 10).empty()) << "B's late record does not count";
  a.settle_webhook(output[0].id, "A", {WebhookAttempt::Outcome::kDelivered, 0, ""});
  auto completed = b.claim_webhooks("B", 60000, 10);
  ASSERT_EQ(completed.size(), 1u);
  EXPECT_EQ(completed[0].event, "completed");
  EXPECT_EQ(nlohmann::json::parse(completed[0].body)["state"], "succeeded");
  b.settle_webhook(completed[0].id, "B", {WebhookAttempt::Outcome::kRetry, 60000, "HTTP 500"});
  EXPECT_TRUE(a.claim_webhooks("A", 60000, 10).empty()) << "due in a minute";

  // A job whose filter leaves an event out gets no delivery for it; a canceled queued job
  // reports its end.
  JobRecord quiet = webhook_job("job-quiet", {"completed"});
  ASSERT_EQ(a.insert(quiet, kInputs, 8), InsertOutcome::kInserted);
  EXPECT_EQ(b.cancel("job-quiet"), CancelOutcome::kCanceled);
  auto canceled = a.claim_webhooks("A", 60000, 10);
  ASSERT_EQ(canceled.size(), 1u);
  EXPECT_EQ(nlohmann::json::parse(canceled[0].body)["state"], "canceled");
  a.settle_webhook(canceled[0].id, "A", {WebhookAttempt::Outcome::kFailed, 0, "refused"});
  // Retention's queries run over the outbox too.
  EXPECT_EQ(a.expire(unix_ms_now() + 1000).size(), 2u);
}

// An animation's record and its three input files, as both stores keep them.
void exercise_animation_record(JobStore& a, JobStore& b) {
  JobRecord job = new_job("job-anim");
  job.kind = kAnimationJob;
  job.parent = "job-parent";
  job.content_file = "rig.json";
  job.style_file = "texture.png";
  job.driving_file = "driving.webm";
  const std::string video = random_bytes((1 << 20) + 5, 3);  // two chunks in PostgreSQL
  ASSERT_EQ(
      a.insert(job,
               {{"rig.json", "{\"rig\": 1}"}, {"texture.png", "texels"}, {"driving.webm", video}},
               8),
      InsertOutcome::kInserted);
  const auto claimed = b.claim("worker", 60000);
  ASSERT_TRUE(claimed);
  EXPECT_EQ(claimed->kind, "animation");
  EXPECT_EQ(claimed->parent, "job-parent");
  EXPECT_EQ(claimed->driving_file, "driving.webm");
  const WorkPaths paths = b.prepare_work(*claimed);
  EXPECT_EQ(testing::read_text(paths.content), "{\"rig\": 1}");
  EXPECT_EQ(testing::read_text(paths.style), "texels");
  EXPECT_EQ(testing::read_text(paths.driving), video);
  EXPECT_EQ(job_to_json(job_view(*a.get("job-anim")))["parent"], "job-parent");
}

class PostgresStoreTest : public ::testing::Test {
 protected:
  std::unique_ptr<PostgresJobStore> open(int connections = 4) {
    return std::make_unique<PostgresJobStore>(url_, dir_.path, connections);
  }
  std::string url_ = p3d::testing::fresh_postgres_database();
  TempDir dir_;
};

TEST_F(PostgresStoreTest, SchemaIsCreatedOnceWhenProcessesStartTogether) {
  std::vector<std::unique_ptr<PostgresJobStore>> stores(4);
  std::vector<std::thread> threads;
  for (auto& store : stores) threads.emplace_back([&] { store = open(); });
  for (auto& t : threads) t.join();
  for (auto& store : stores) EXPECT_EQ(store->schema_version(), 3);
  stores.clear();
  EXPECT_EQ(open()->schema_version(), 3);  // reopened: nothing applied twice
}

// Opened on demand under load, each new connection stalled the requests queued behind it.
TEST_F(PostgresStoreTest, OpensItsConnectionsAtStart) {
  const auto store = open(5);
  const auto backends = [&] {
    const p3d::testing::ProcessResult r =
        p3d::testing::run_process("psql '" + url_ +
                                  "' -Atc 'SELECT count(*) FROM pg_stat_activity"
                                  " WHERE datname = current_database() AND pid <> pg_backend_pid()"
                                  " AND backend_type = $$client backend$$'");
    return r.status == 0 ? std::stoi(r.output) : -1;
  };
  int seen = 0;
  EXPECT_TRUE(eventually([&] { return (seen = backends()) == 5 + 1; })) << seen;  // + listener
  store->get("no-such-job");
  EXPECT_EQ(backends(), 5 + 1);  // used, not grown
}

TEST_F(PostgresStoreTest, AdmissionAndIdempotencyHoldAcrossReplicas) {
  auto a = open(), b = open();
  JobRecord first = new_job("job-a", "key-1");
  ASSERT_EQ(a->insert(first, kInputs, 2), InsertOutcome::kInserted);
  JobRecord retry = new_job("job-b", "key-1");
  EXPECT_EQ(b->insert(retry, kInputs, 2), InsertOutcome::kDuplicate);
  EXPECT_EQ(retry.id, "job-a");  // the replay gets the first job
  JobRecord second = new_job("job-c");
  ASSERT_EQ(b->insert(second, kInputs, 2), InsertOutcome::kInserted);
  JobRecord third = new_job("job-d");
  EXPECT_EQ(a->insert(third, kInputs, 2), InsertOutcome::kQueueFull);  // 2 queued, anywhere
  EXPECT_FALSE(b->get("job-d"));
  EXPECT_EQ(b->queue_position(*b->get("job-c")), 1);
}

// 16 workers, each with its own store (its own connections, as separate processes would have),
// run sleeping jobs: every job runs exactly once. Prints the throughput.
TEST_F(PostgresStoreTest, SixteenWorkersNeverClaimAJobTwice) {
  constexpr int kWorkers = 16, kJobs = 160;
  std::mutex mutex;
  std::map<std::string, int> runs;
  const JobFn sleeping = [&](const JobInput& input, const ProgressFn&, const std::atomic<bool>&) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      ++runs[input.output_dir.parent_path().filename().string()];
    }
    std::this_thread::sleep_for(milliseconds(50));
    return JobOutcome{};
  };
  Metrics metrics;
  std::vector<std::unique_ptr<PostgresJobStore>> stores;
  std::vector<std::unique_ptr<JobRunner>> runners;
  RunnerOptions options;
  options.workers = 1;
  options.queue_size = kJobs;
  options.exclusive_store = false;
  auto api = open();
  for (int i = 0; i < kJobs; ++i) {
    JobRecord job = new_job("job-" + std::to_string(1000 + i));
    ASSERT_EQ(api->insert(job, kInputs, kJobs), InsertOutcome::kInserted);
  }
  const auto started = Clock::now();
  for (int i = 0; i < kWorkers; ++i) {
    stores.push_back(open(2));
    runners.push_back(std::make_unique<JobRunner>(*stores.back(), sleeping, options, metrics));
    runners.back()->start();
  }
  ASSERT_TRUE(
      eventually([&] { return api->count_by_state()["succeeded"] == kJobs; }, milliseconds(60000)));
  const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
  for (auto& runner : runners) runner->shutdown(milliseconds(0));
  EXPECT_EQ(runs.size(), size_t(kJobs));
  for (const auto& [id, count] : runs) EXPECT_EQ(count, 1) << id;
  for (const JobRecord& job : api->list(std::nullopt, std::nullopt, kJobs, 0)) {
    EXPECT_EQ(job.attempts, 1) << job.id;
  }
  std::printf("%d workers ran %d jobs of 50 ms in %.2f s: %.0f jobs/s (ideal %.0f)\n", kWorkers,
              kJobs, seconds, kJobs / seconds, kWorkers / 0.05);
}

// The bare queue: 16 threads with their own stores claim and finish 800 empty jobs.
TEST_F(PostgresStoreTest, ClaimThroughputOfSixteenClaimers) {
  constexpr int kClaimers = 16, kJobs = 800;
  auto api = open();
  for (int i = 0; i < kJobs; ++i) {
    JobRecord job = new_job("job-" + std::to_string(10000 + i));
    ASSERT_EQ(api->insert(job, {}, kJobs), InsertOutcome::kInserted);
  }
  std::vector<std::unique_ptr<PostgresJobStore>> stores;
  for (int i = 0; i < kClaimers; ++i) stores.push_back(open(1));
  std::mutex mutex;
  std::multiset<std::string> claimed;
  const auto started = Clock::now();
  std::vector<std::thread> threads;
  for (int i = 0; i < kClaimers; ++i) {
    threads.emplace_back([&, i] {
      const std::string worker = "claimer-" + std::to_string(i);
      while (auto job = stores[size_t(i)]->claim(worker, 10000)) {
        stores[size_t(i)]->finish(job->id, worker, Finish{});
        std::lock_guard<std::mutex> lock(mutex);
        claimed.insert(job->id);
      }
    });
  }
  for (auto& t : threads) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - started).count();
  EXPECT_EQ(claimed.size(), size_t(kJobs));
  EXPECT_EQ(std::set<std::string>(claimed.begin(), claimed.end()).size(), size_t(kJobs));
  std::printf("%d claimers: %d claims + finishes in %.2f s: %.0f jobs/s\n", kClaimers, kJobs,
              seconds, kJobs / seconds);
}

TEST_F(PostgresStoreTest, ALapsedLeaseRequeuesThenFailsAfterTheLastAttempt) {
  auto a = open(), b = open();
  JobRecord job = new_job("job-lease");
  ASSERT_EQ(a->insert(job, kInputs, 10), InsertOutcome::kInserted);
  ASSERT_TRUE(a->claim("worker-a", 300));
  bool cancel = true;
  EXPECT_TRUE(a->renew("job-lease", "worker-a", 300, &cancel));
  EXPECT_FALSE(cancel);
  EXPECT_TRUE(b->reclaim(false, 2).empty());  // still held
  std::this_thread::sleep_for(milliseconds(400));
  const auto requeued = b->reclaim(false, 2);
  ASSERT_EQ(requeued.size(), 1u);
  EXPECT_FALSE(requeued[0].failed);
  EXPECT_EQ(b->get("job-lease")->state, JobState::kQueued);
  // The first holder is told it lost the job, and cannot finish it.
  EXPECT_FALSE(a->renew("job-lease", "worker-a", 300, &cancel));
  EXPECT_FALSE(a->finish("job-lease", "worker-a", Finish{}));
  const auto second = b->claim("worker-b", 300);
  ASSERT_TRUE(second);
  EXPECT_EQ(second->attempts, 2);
  std::this_thread::sleep_for(milliseconds(400));
  const auto failed = a->reclaim(false, 2);
  ASSERT_EQ(failed.size(), 1u);
  EXPECT_TRUE(failed[0].failed);
  const JobRecord end = *a->get("job-lease");
  EXPECT_EQ(end.state, JobState::kFailed);
  ASSERT_TRUE(end.error);
  EXPECT_EQ(end.error->code, "interrupted");
}

// A runner on store A runs the job; DELETE arrives through store B (another replica).
TEST_F(PostgresStoreTest, ACancelOnOneReplicaStopsTheJobOnAnotherWithinTwoSeconds) {
  auto a = open(), b = open();
  Metrics metrics;
  RunnerOptions options;
  options.exclusive_store = false;
  const JobFn waits_for_cancel = [](const JobInput&, const ProgressFn& progress,
                                    const std::atomic<bool>& cancel) {
    progress({"texture", 1, 100, 0.01, {}, 0});
    const auto until = Clock::now() + std::chrono::seconds(20);
    while (!cancel && Clock::now() < until) std::this_thread::sleep_for(milliseconds(5));
    if (cancel) throw Error(ErrorCode::kCanceled, "canceled");
    return JobOutcome{};
  };
  JobRunner worker(*a, waits_for_cancel, options, metrics);
  worker.start();
  JobRecord job = new_job("job-cancel");
  ASSERT_EQ(b->insert(job, kInputs, 10), InsertOutcome::kInserted);
  ASSERT_TRUE(eventually([&] { return b->get("job-cancel")->progress > 0; }));
  const uint64_t seen = b->changes().count();
  const auto asked = Clock::now();
  EXPECT_EQ(b->cancel("job-cancel"), CancelOutcome::kCancelRequested);
  ASSERT_TRUE(eventually([&] { return b->get("job-cancel")->state == JobState::kCanceled; },
                         milliseconds(2000)));
  const double latency = std::chrono::duration<double>(Clock::now() - asked).count();
  EXPECT_NE(b->changes().count(), seen);  // B heard about it through NOTIFY
  std::printf("canceled on the other replica's worker after %.3f s\n", latency);
  worker.shutdown(milliseconds(0));
}

// The heartbeat renewing a job while the job's end is being recorded finds it no longer running;
// that is no lost lease (the soak's workers warned "lease lost" for about one job in five).
TEST_F(PostgresStoreTest, AJobsEndIsNoLostLease) {
  constexpr int kJobs = 30;
  std::ostringstream log;
  auto previous = spdlog::default_logger();
  spdlog::set_default_logger(std::make_shared<spdlog::logger>(
      "test", std::make_shared<spdlog::sinks::ostream_sink_mt>(log)));
  auto store = open();
  Metrics metrics;
  RunnerOptions options;
  options.exclusive_store = false;
  options.queue_size = kJobs;
  options.lease_s = 0.6;  // a renewal every 200 ms, often during a job's last write
  {
    JobRunner worker(*store, p3d::testing::fake_job, options, metrics);
    worker.start();
    for (int i = 0; i < kJobs; ++i) {
      JobRecord job = new_job("job-end-" + std::to_string(i));
      ASSERT_EQ(store->insert(job, kInputs, kJobs), InsertOutcome::kInserted);
    }
    EXPECT_TRUE(eventually([&] { return store->count_by_state()["succeeded"] == kJobs; },
                           milliseconds(60000)));
    worker.shutdown(milliseconds(0));
  }
  spdlog::set_default_logger(previous);
  for (const JobRecord& job : store->list(std::nullopt, std::nullopt, kJobs, 0)) {
    EXPECT_EQ(job.attempts, 1) << job.id;
  }
  EXPECT_EQ(log.str().find("lease"), std::string::npos) << log.str();
}

TEST_F(PostgresStoreTest, ChangesAndNewJobsReachEveryStore) {
  auto a = open(), b = open();
  const uint64_t changes = b->changes().count(), work = b->work().count();
  JobRecord job = new_job("job-feed");
  ASSERT_EQ(a->insert(job, kInputs, 10), InsertOutcome::kInserted);
  EXPECT_NE(b->work().wait(work, milliseconds(3000)), work);
  ASSERT_TRUE(a->claim("worker-a", 10000));
  const uint64_t before_progress = b->changes().wait(changes, milliseconds(3000));
  EXPECT_NE(before_progress, changes);
  a->set_progress("job-feed", "texture", 0.5, nlohmann::json{{"step", 3}}, false);
  EXPECT_NE(b->changes().wait(before_progress, milliseconds(3000)), before_progress);
  const JobRecord seen = *b->get("job-feed");
  EXPECT_EQ(seen.stage, "texture");
  EXPECT_DOUBLE_EQ(seen.progress, 0.5);
  EXPECT_EQ(seen.live, nlohmann::json({{"step", 3}}));
  EXPECT_GT(seen.version, job.version);
  std::mutex mutex;
  std::vector<std::string> told;
  a->on_cancel([&](const std::string& id) {
    std::lock_guard<std::mutex> lock(mutex);
    told.push_back(id);
  });
  EXPECT_EQ(b->cancel("job-feed"), CancelOutcome::kCancelRequested);
  EXPECT_TRUE(eventually([&] {
    std::lock_guard<std::mutex> lock(mutex);
    return told == std::vector<std::string>{"job-feed"};
  }));
  a->on_cancel(nullptr);
}

// Inputs go in through one replica and come out on a worker; results larger than a chunk come
// back whole and in ranges through another.
TEST_F(PostgresStoreTest, FilesTravelBetweenStoresAndStreamInRanges) {
  auto api = open(), worker = open(), other = open();
  const std::string content = random_bytes(1500000, 1), style = random_bytes(10, 2);
  JobRecord job = new_job("job-files");
  ASSERT_EQ(api->insert(job, {{"content.png", content}, {"style.png", style}}, 10),
            InsertOutcome::kInserted);
  ASSERT_TRUE(worker->claim("w", 10000));
  const WorkPaths paths = worker->prepare_work(job);
  std::ifstream in(paths.content, std::ios::binary);
  EXPECT_EQ(std::string(std::istreambuf_iterator<char>(in), {}), content);
  EXPECT_TRUE(fs::is_empty(paths.work_dir));
  // A live picture, replaced while the job runs, is read whole on another store each time.
  auto read_live = [&](JobStore& store) {
    std::string out;
    store.read_file("job-files", JobStore::FileKind::kLive, "preview.png", 0, INT64_MAX,
                    [&](const char* data, size_t size) {
                      out.append(data, size);
                      return true;
                    });
    return out;
  };
  for (unsigned version = 1; version <= 2; ++version) {
    const std::string picture = random_bytes(300000 * version, 10 + version);
    std::ofstream(paths.work_dir / "preview.png", std::ios::binary) << picture;
    worker->publish_live_file("job-files", "preview.png");
    EXPECT_EQ(read_live(*other), picture);
  }
  fs::remove(paths.work_dir / "preview.png");
  const std::string model = random_bytes(2500000, 3);
  std::ofstream(paths.work_dir / "model.glb", std::ios::binary) << model;
  std::ofstream(paths.work_dir / "result.json", std::ios::binary) << "";
  Finish done;
  done.artifacts = {{"model.glb", int64_t(model.size()), "x"}, {"result.json", 0, "y"}};
  ASSERT_TRUE(worker->finish("job-files", "w", done));
  EXPECT_FALSE(fs::exists(paths.work_dir));  // the worker's scratch copy is gone
  EXPECT_THROW(read_live(*other), Error);    // live pictures end with the job
  EXPECT_EQ(read_all(*other, "job-files", "model.glb", 0, int64_t(model.size())), model);
  const int64_t across = (1 << 20) - 7;  // a range over a chunk boundary
  EXPECT_EQ(read_all(*other, "job-files", "model.glb", across, 100), model.substr(across, 100));
  EXPECT_EQ(read_all(*other, "job-files", "model.glb", 2400000, 200000), model.substr(2400000));
  EXPECT_EQ(read_all(*other, "job-files", "result.json", 0, 0), "");
  EXPECT_THROW(read_all(*other, "job-files", "views/0.png", 0, 1), Error);
  EXPECT_EQ(other->cancel("job-files"), CancelOutcome::kDeleted);
  EXPECT_THROW(read_all(*other, "job-files", "model.glb", 0, 1), Error);
}

TEST_F(PostgresStoreTest, OneJanitorExpiresEachJobOnce) {
  auto a = open(), b = open();
  for (int i = 0; i < 20; ++i) {
    JobRecord job = new_job("old-" + std::to_string(i));
    ASSERT_EQ(a->insert(job, kInputs, 100), InsertOutcome::kInserted);
    ASSERT_TRUE(a->claim("w", 10000));
    ASSERT_TRUE(a->finish(job.id, "w", Finish{}));
  }
  std::vector<std::string> by_a, by_b;
  const int64_t later = unix_ms_now() + 1000;
  std::thread ta([&] {
    for (int i = 0; i < 5; ++i) {
      for (auto& id : a->expire(later)) by_a.push_back(id);
    }
  });
  std::thread tb([&] {
    for (int i = 0; i < 5; ++i) {
      for (auto& id : b->expire(later)) by_b.push_back(id);
    }
  });
  ta.join();
  tb.join();
  std::set<std::string> all(by_a.begin(), by_a.end());
  all.insert(by_b.begin(), by_b.end());
  EXPECT_EQ(by_a.size() + by_b.size(), 20u);
  EXPECT_EQ(all.size(), 20u);
  EXPECT_TRUE(a->count_by_state().empty());
}

// A worker killed mid-job leaves the job's scratch folder; the janitor of the worker started
// again on the same data dir removes it, and keeps the folders of jobs running now.
TEST_F(PostgresStoreTest, TheJanitorRemovesScratchOfJobsThatNoLongerRun) {
  auto store = open();
  JobRecord killed = new_job("killed"), running = new_job("running");
  ASSERT_EQ(store->insert(killed, kInputs, 100), InsertOutcome::kInserted);
  ASSERT_EQ(store->insert(running, kInputs, 100), InsertOutcome::kInserted);
  const auto first = store->claim("dead-worker", 10);
  ASSERT_TRUE(first);
  ASSERT_EQ(first->id, "killed");
  store->prepare_work(*first);
  const auto second = store->claim("live-worker", 60000);
  ASSERT_TRUE(second);
  store->prepare_work(*second);
  const fs::path scratch = dir_.path / "scratch";
  ASSERT_TRUE(fs::exists(scratch / "killed" / "input"));
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_EQ(store->reclaim(false, 2).size(), 1u);  // the dead worker's lease lapsed: requeued
  store->expire(unix_ms_now() - 3600000);
  EXPECT_FALSE(fs::exists(scratch / "killed"));
  EXPECT_TRUE(fs::exists(scratch / "running" / "input"));
  fs::create_directories(scratch / "never-stored");
  store->expire(unix_ms_now() - 3600000);
  EXPECT_FALSE(fs::exists(scratch / "never-stored"));
  EXPECT_TRUE(fs::exists(scratch / "running" / "input"));
}

// A field of the KEDA postgresql trigger in deploy/k8s/worker-autoscaling.yaml, as committed:
// its one `NAME: "VALUE"` line. Only a double-quoted scalar without escapes is read; any other
// form fails here instead of being read wrong.
std::string autoscaling_trigger_field(const std::string& name) {
  std::ifstream in(fs::path(P3D_SOURCE_DIR) / "deploy" / "k8s" / "worker-autoscaling.yaml");
  const std::regex line("^\\s*" + name + ":\\s*(.*?)\\s*$");
  const std::regex quoted(R"re("([^"\\]*)")re");
  std::vector<std::string> values;
  std::smatch m;
  for (std::string text; std::getline(in, text);) {
    if (std::regex_match(text, m, line)) values.push_back(m[1]);
  }
  if (values.size() != 1) {
    throw std::runtime_error("worker-autoscaling.yaml: " + std::to_string(values.size()) + " '" +
                             name + ":' lines, want 1");
  }
  if (!std::regex_match(values[0], m, quoted)) {
    throw std::runtime_error("worker-autoscaling.yaml: " + name +
                             " is not one double-quoted string: " + values[0]);
  }
  return m[1];
}

// KEDA scales the workers to ceil(count / targetQueryValue), the count being what the trigger's
// query returns. Run here as committed against a real store, with jobs put in each state by the
// store itself: a claimed job keeps its worker while it computes (counting only queued jobs read
// 0 once the queue was claimed, and KEDA scaled the workers away mid-job) and finished jobs free
// theirs.
TEST_F(PostgresStoreTest, WorkerAutoscalingQueryKeepsAWorkerForEveryQueuedAndRunningJob) {
  const std::string query = autoscaling_trigger_field("query");
  const int64_t target = std::stoll(autoscaling_trigger_field("targetQueryValue"));
  ASSERT_GT(target, 0);
  auto api = open(), worker = open();
  pqxx::connection scaler(url_);  // KEDA's own connection, as the trigger's user
  const auto count = [&] {
    pqxx::nontransaction tx(scaler);
    return tx.exec1(query)[0].as<int64_t>();
  };
  // Workers a scaler reading `count` keeps: ceil(count / target). worker.yaml runs one job per
  // worker (PORTRAIT3D_WORKERS=1, which deploy_manifests_check.mjs holds the target to).
  const auto replicas = [&] { return (count() + target - 1) / target; };
  const auto states = [&] { return api->count_by_state(); };
  using States = std::map<std::string, int64_t>;

  EXPECT_EQ(count(), 0);
  for (const char* id : {"a", "b", "c", "d"}) {
    JobRecord job = new_job(id);
    ASSERT_EQ(api->insert(job, kInputs, 10), InsertOutcome::kInserted);
  }
  EXPECT_EQ(count(), 4);

  // Four workers claim the whole queue: nothing is queued, and each running job keeps its worker.
  for (const char* w : {"w1", "w2", "w3", "w4"}) ASSERT_TRUE(worker->claim(w, 60000));
  ASSERT_EQ(states(), (States{{"running", 4}}));
  EXPECT_EQ(count(), 4);
  EXPECT_GE(replicas(), 4);

  // A job whose cancel is requested still runs on its worker until that worker stops it.
  EXPECT_EQ(api->cancel("c"), CancelOutcome::kCancelRequested);
  EXPECT_EQ(count(), 4);

  // Finished jobs, whatever the outcome, need no worker.
  ASSERT_TRUE(worker->finish("a", "w1", Finish{}));
  Finish failed;
  failed.state = JobState::kFailed;
  failed.error = JobFailure{"internal", "a test failure"};
  ASSERT_TRUE(worker->finish("b", "w2", failed));
  Finish canceled;
  canceled.state = JobState::kCanceled;
  ASSERT_TRUE(worker->finish("c", "w3", canceled));
  ASSERT_EQ(states(), (States{{"succeeded", 1}, {"failed", 1}, {"canceled", 1}, {"running", 1}}));
  EXPECT_EQ(count(), 1);
  EXPECT_GE(replicas(), 1);

  // A new queued job beside the running one: two jobs, two workers.
  JobRecord e = new_job("e");
  ASSERT_EQ(api->insert(e, kInputs, 10), InsertOutcome::kInserted);
  EXPECT_EQ(count(), 2);
  EXPECT_GE(replicas(), 2);
  EXPECT_EQ(api->cancel("e"), CancelOutcome::kCanceled);  // canceled while queued
  EXPECT_EQ(count(), 1);

  ASSERT_TRUE(worker->finish("d", "w4", Finish{}));
  ASSERT_EQ(states(), (States{{"succeeded", 2}, {"failed", 1}, {"canceled", 2}}));
  EXPECT_EQ(count(), 0);  // five finished jobs: the workers may go (down to minReplicaCount)
}

// A database written by the first release (no migrations table, no lease columns) is upgraded
// in place and its jobs read back.
TEST_F(PostgresStoreTest, AnimationRecordsAndTheirFilesTravelBetweenStores) {
  auto a = open();
  auto b = open();
  exercise_animation_record(*a, *b);
}

TEST_F(PostgresStoreTest, UpgradesADatabaseOfTheWebhookRelease) {
  {
    // The schema of the release before driving videos (steps 1 and 2), with one job.
    pqxx::connection c(url_);
    pqxx::work tx(c);
    tx.exec(
        "CREATE TABLE schema_migrations (version INTEGER PRIMARY KEY,"
        " applied_at TIMESTAMPTZ NOT NULL DEFAULT now());"
        "INSERT INTO schema_migrations (version) VALUES (1), (2);"
        "CREATE TABLE jobs (seq BIGSERIAL PRIMARY KEY, id TEXT NOT NULL UNIQUE,"
        " owner TEXT NOT NULL, idempotency_key TEXT, state TEXT NOT NULL,"
        " stage TEXT NOT NULL DEFAULT '', progress DOUBLE PRECISION NOT NULL DEFAULT 0,"
        " live TEXT NOT NULL DEFAULT 'null', version BIGINT NOT NULL DEFAULT 1,"
        " cancel_requested BOOLEAN NOT NULL DEFAULT false, worker TEXT NOT NULL DEFAULT '',"
        " lease_until TIMESTAMPTZ, params TEXT NOT NULL, content_file TEXT NOT NULL,"
        " style_file TEXT NOT NULL, attempts INTEGER NOT NULL DEFAULT 0, error_code TEXT,"
        " error_message TEXT, stage_seconds TEXT NOT NULL DEFAULT '{}',"
        " artifacts TEXT NOT NULL DEFAULT '[]', created_ms BIGINT NOT NULL,"
        " started_ms BIGINT NOT NULL DEFAULT 0, finished_ms BIGINT NOT NULL DEFAULT 0);"
        "CREATE TABLE job_files (job_id TEXT NOT NULL REFERENCES jobs(id) ON DELETE CASCADE,"
        " kind TEXT NOT NULL, name TEXT NOT NULL, chunk INTEGER NOT NULL, data BYTEA NOT NULL,"
        " PRIMARY KEY (job_id, kind, name, chunk));"
        "CREATE TABLE webhook_deliveries (seq BIGSERIAL PRIMARY KEY, id TEXT NOT NULL UNIQUE,"
        " job_id TEXT NOT NULL, event TEXT NOT NULL, url TEXT NOT NULL, body TEXT NOT NULL,"
        " state TEXT NOT NULL DEFAULT 'pending', attempts INTEGER NOT NULL DEFAULT 0,"
        " due_at TIMESTAMPTZ NOT NULL DEFAULT clock_timestamp(),"
        " holder TEXT NOT NULL DEFAULT '', lease_until TIMESTAMPTZ,"
        " last_error TEXT NOT NULL DEFAULT '', created_ms BIGINT NOT NULL,"
        " settled_ms BIGINT NOT NULL DEFAULT 0);"
        "INSERT INTO jobs (id, owner, state, params, content_file, style_file, created_ms)"
        " VALUES ('old', '', 'queued', '{}', 'c.png', 's.png', 5);"
        "INSERT INTO job_files VALUES ('old', 'input', 'c.png', 0, 'c'),"
        " ('old', 'input', 's.png', 0, 's');");
    tx.commit();
  }
  auto store = open();
  EXPECT_EQ(store->schema_version(), 3);
  const auto job = store->get("old");
  ASSERT_TRUE(job);
  EXPECT_EQ(job->kind, "stylize");
  EXPECT_EQ(job->parent, "");
  EXPECT_EQ(job->driving_file, "");
  const auto claimed = store->claim("me", 60000);
  ASSERT_TRUE(claimed);
  const WorkPaths paths = store->prepare_work(*claimed);
  EXPECT_EQ(testing::read_text(paths.content), "c");
  EXPECT_EQ(paths.driving, fs::path());
}

TEST_F(PostgresStoreTest, WebhookOutboxAcrossReplicas) {
  auto a = open(), b = open();
  exercise_webhook_outbox(*a, *b);
}

// 40 deliveries due at once, 8 replicas claiming them together: each is claimed exactly once.
TEST_F(PostgresStoreTest, EightReplicasNeverClaimADeliveryTwice) {
  auto setup = open();
  for (int i = 0; i < 40; ++i) {
    JobRecord job = webhook_job("job-" + std::to_string(i), {"completed"});
    ASSERT_EQ(setup->insert(job, kInputs, 100), InsertOutcome::kInserted);
    ASSERT_EQ(setup->cancel(job.id), CancelOutcome::kCanceled);
  }
  std::mutex mutex;
  std::multiset<std::string> claimed;
  std::vector<std::thread> threads;
  for (int r = 0; r < 8; ++r) {
    threads.emplace_back([&, r] {
      auto store = open(1);
      for (;;) {
        const auto got = store->claim_webhooks("replica-" + std::to_string(r), 60000, 2);
        if (got.empty()) return;
        std::lock_guard<std::mutex> lock(mutex);
        for (const WebhookDelivery& d : got) claimed.insert(d.id);
      }
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(claimed.size(), 40u);
  EXPECT_EQ(std::set<std::string>(claimed.begin(), claimed.end()).size(), 40u);
}

TEST(SqliteStoreTest, WebhookOutbox) {
  TempDir dir;
  SqliteJobStore store(dir.path);
  exercise_webhook_outbox(store, store);
}

// The embedded store's next process takes up the deliveries its killed predecessor held.
TEST(SqliteStoreTest, ARestartFreesClaimedDeliveries) {
  TempDir dir;
  {
    SqliteJobStore store(dir.path);
    JobRecord job = webhook_job("job-hook", {"completed"});
    ASSERT_EQ(store.insert(job, kInputs, 8), InsertOutcome::kInserted);
    ASSERT_EQ(store.cancel("job-hook"), CancelOutcome::kCanceled);
    ASSERT_EQ(store.claim_webhooks("dead", 3600000, 10).size(), 1u);
  }
  SqliteJobStore store(dir.path);
  EXPECT_TRUE(store.claim_webhooks("next", 60000, 10).empty()) << "still leased";
  store.reclaim(true, 2);
  const auto freed = store.claim_webhooks("next", 60000, 10);
  ASSERT_EQ(freed.size(), 1u);
  EXPECT_EQ(freed[0].attempts, 2);
}

// More concurrent reads than readers wait for one and open none: the process's descriptors stay
// as they were (readers opened on demand stayed open, 2 descriptors each, and the soak's idle
// descriptor count grew with the busiest moment it had seen).
TEST(SqliteStoreTest, ABurstOfReadersOpensNoConnection) {
  TempDir dir;
  SqliteJobStore store(dir.path);
  JobRecord job = webhook_job("job-read", {"completed"});
  ASSERT_EQ(store.insert(job, kInputs, 8), InsertOutcome::kInserted);
  const auto descriptors = [] {
    return std::distance(fs::directory_iterator("/proc/self/fd"), fs::directory_iterator());
  };
  const auto before = descriptors();
  // Rounds of 16 readers until one round had more at once than there are readers.
  for (int round = 0; round < 200 && store.reader_counts().peak_waiting == 0; ++round) {
    std::vector<std::thread> threads;
    for (int t = 0; t < 16; ++t) {
      threads.emplace_back([&] {
        for (int i = 0; i < 50; ++i) ASSERT_TRUE(store.get("job-read"));
      });
    }
    for (auto& t : threads) t.join();
  }
  const auto counts = store.reader_counts();
  ASSERT_GT(counts.peak_waiting, 0u) << "the reads never overlapped";
  EXPECT_EQ(counts.open, SqliteJobStore::kReaders);
  EXPECT_EQ(counts.idle, SqliteJobStore::kReaders);
  EXPECT_EQ(descriptors(), before);
}

TEST(SqliteStoreTest, AnimationRecordsAndTheirFiles) {
  TempDir dir;
  SqliteJobStore store(dir.path);
  exercise_animation_record(store, store);
}

TEST(SqliteStoreTest, UpgradesADatabaseOfTheFirstRelease) {
  TempDir dir;
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir.path / "jobs.db").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE jobs (seq INTEGER PRIMARY KEY AUTOINCREMENT, id TEXT NOT "
                         "NULL UNIQUE, owner TEXT NOT NULL, idempotency_key TEXT, state TEXT NOT "
                         "NULL, stage TEXT NOT NULL DEFAULT '', params TEXT NOT NULL, "
                         "content_file TEXT NOT NULL, style_file TEXT NOT NULL, attempts INTEGER "
                         "NOT NULL DEFAULT 0, error_code TEXT, error_message TEXT, stage_seconds "
                         "TEXT NOT NULL DEFAULT '{}', artifacts TEXT NOT NULL DEFAULT '[]', "
                         "created_ms INTEGER NOT NULL, started_ms INTEGER NOT NULL DEFAULT 0, "
                         "finished_ms INTEGER NOT NULL DEFAULT 0);"
                         "INSERT INTO jobs (id, owner, state, params, content_file, style_file, "
                         "created_ms) VALUES ('old', '', 'queued', '{}', 'c.png', 's.png', 5);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
  fs::create_directories(dir.path / "jobs" / "old" / "input");  // its files survive the upgrade
  SqliteJobStore store(dir.path);
  EXPECT_EQ(store.schema_version(), 4);
  const auto job = store.get("old");
  ASSERT_TRUE(job);
  EXPECT_EQ(job->state, JobState::kQueued);
  EXPECT_EQ(job->version, 1);
  EXPECT_EQ(job->created_ms, 5);
  // An old job is a stylization without a driving video.
  EXPECT_EQ(job->kind, "stylize");
  EXPECT_EQ(job->parent, "");
  EXPECT_EQ(job->driving_file, "");
  EXPECT_EQ(store.prepare_work(*job).driving, fs::path());
  const auto claimed = store.claim("me", 1000);
  ASSERT_TRUE(claimed);
  EXPECT_EQ(claimed->id, "old");
  EXPECT_EQ(claimed->attempts, 1);
  EXPECT_TRUE(fs::exists(dir.path / "jobs" / "old"));
}

}  // namespace
}  // namespace p3d::server
