// The distributed mode end to end (issue 11): API replicas (`portrait3d serve --workers 0`) and
// worker processes (`portrait3d worker`) of the real build, the real pipeline on small jobs,
// one shared PostgreSQL 15 store (the ctest fixture "postgres"; every test has a fresh database
// and its own processes). Faults are real: kill -9 of a worker and of an API replica, cancels
// through the other replica and of a dead worker's job, SIGTERM drain. Each test prints its
// timings ("[cluster] ...").

#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "pipeline/core/sha256.h"
#include "tests/server/server_support.h"
#include "tests/server/service_process.h"
#include "tests/support/run_process.h"
#include "tests/support/test_postgres.h"

namespace p3d::server {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using nlohmann::json;
using p3d::testing::body_of;
using p3d::testing::describe_wait_status;
using p3d::testing::job_form;
using p3d::testing::json_log_lines;
using p3d::testing::read_file;
using p3d::testing::ServiceProcess;
namespace fs = std::filesystem;

const fs::path kPhotos = fs::path(P3D_SOURCE_DIR) / ".deps/test-photos";

// The smallest job the API allows but for `iterations` (texture iterations, ~0.5 s each here).
std::string small_params(int iterations, int seed) {
  return json{{"preset", "fast"},
              {"iterations", iterations},
              {"view_size", 64},
              {"texture_size", 128},
              {"seed", seed}}
      .dump();
}

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// A field of a job view or event data; "" or 0 when it is not there (a failed poll, say).
std::string text(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_string() ? j[key].get<std::string>() : "";
}
double number(const json& j, const char* key) {
  return j.is_object() && j.contains(key) && j[key].is_number() ? j[key].get<double>() : 0;
}

bool is_terminal(const json& job) {
  const std::string state = text(job, "state");
  return state == "succeeded" || state == "failed" || state == "canceled";
}

json get_job(httplib::Client& client, const std::string& id) {
  auto res = client.Get(("/v1/jobs/" + id).c_str());
  if (!res || res->status != 200) return json();
  return json::parse(res->body, nullptr, false);
}

// Polls the job every `period` until `done(job)` or `timeout`; returns the last view.
json poll_job(httplib::Client& client, const std::string& id,
              const std::function<bool(const json&)>& done, std::chrono::milliseconds timeout,
              std::chrono::milliseconds period = 20ms) {
  const auto deadline = Clock::now() + timeout;
  json job;
  for (;;) {
    job = get_job(client, id);
    if ((job.is_object() && done(job)) || Clock::now() >= deadline) return job;
    std::this_thread::sleep_for(period);
  }
}

// How many lines of a JSON log job `id` caused whose message starts with `prefix`.
int count_job_lines(const std::string& log, const std::string& id, const std::string& prefix) {
  int n = 0;
  for (const json& line : json_log_lines(log)) {
    n += line.is_object() && line.value("job_id", "") == id &&
         line.value("msg", "").rfind(prefix, 0) == 0;
  }
  return n;
}

// count_job_lines once at least one such line is there, or after `timeout`: a process logs what
// it did just after the store recorded it, so a client can see the change before the line.
int await_job_lines(const std::function<std::string()>& read_log, const std::string& id,
                    const std::string& prefix, std::chrono::milliseconds timeout = 10s) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    const int n = count_job_lines(read_log(), id, prefix);
    if (n > 0 || Clock::now() >= deadline) return n;
    std::this_thread::sleep_for(20ms);
  }
}

// One Server-Sent Event of GET /v1/jobs/{id}/events.
struct SseEvent {
  std::string event;
  int64_t id = -1;
  json data;
};

// Splits a text/event-stream into events as its bytes arrive (comments are skipped).
class SseParser {
 public:
  std::vector<SseEvent> feed(const char* data, size_t size) {
    buffer_.append(data, size);
    std::vector<SseEvent> events;
    for (size_t end; (end = buffer_.find("\n\n")) != std::string::npos;) {
      const std::string block = buffer_.substr(0, end);
      buffer_.erase(0, end + 2);
      SseEvent e;
      std::istringstream lines(block);
      for (std::string line; std::getline(lines, line);) {
        if (line.rfind("event: ", 0) == 0) e.event = line.substr(7);
        if (line.rfind("id: ", 0) == 0) e.id = std::stoll(line.substr(4));
        if (line.rfind("data: ", 0) == 0) e.data = json::parse(line.substr(6), nullptr, false);
      }
      if (!e.event.empty() || e.id >= 0) events.push_back(std::move(e));
    }
    return events;
  }

 private:
  std::string buffer_;
};

std::string describe(const std::vector<SseEvent>& events) {
  std::string out;
  for (const SseEvent& e : events) {
    out += e.event + " id " + std::to_string(e.id) + " " + text(e.data, "state") + "/" +
           text(e.data, "stage") + " " + std::to_string(number(e.data, "progress")) + "\n";
  }
  return out;
}

// API replicas and workers on one fresh database, all in one temporary folder. The destructor
// kills (SIGKILL) whatever still runs, then removes the folder.
class Cluster {
 public:
  Cluster() : store_(p3d::testing::fresh_postgres_database()) {}

  // An API replica: no workers, a port chosen by the system, room for a burst of submissions.
  void add_api(const std::string& name) {
    apis_.push_back(
        start(name, {"serve", "--workers", "0", "--store", store_, "--port", "0", "--data-dir",
                     (dir_.path() / name).string(), "--queue-size", "64"}));
  }

  // A worker process: one job at a time on one compute thread, a 3 s lease.
  void add_worker(const std::string& name, const std::vector<std::string>& extra = {}) {
    const std::string data_dir = (dir_.path() / name).string();
    std::vector<std::string> args{
        "--threads", "1",          "worker",           "--store", store_,
        "--workers", "1",          "--worker-threads", "1",       "--health-port",
        "0",         "--data-dir", data_dir,           "--lease", "3s"};
    args.insert(args.end(), extra.begin(), extra.end());
    workers_.push_back(start(name, args));
  }

  // The layout of the fault tests: one API replica and two workers (`worker_extra` for both).
  void add_api_and_two_workers(const std::vector<std::string>& worker_extra = {}) {
    add_api("api");
    add_worker("worker-0", worker_extra);
    add_worker("worker-1", worker_extra);
  }

  // A client of API replica `i` that waits up to a minute for an answer.
  std::unique_ptr<httplib::Client> client(size_t i) {
    auto c = std::make_unique<httplib::Client>("127.0.0.1", api(i).port());
    c->set_read_timeout(60);
    return c;
  }

  // Every process started so far listens (its log says so), or a failure with their logs.
  ::testing::AssertionResult all_listening(std::chrono::seconds timeout = 120s) {
    const auto deadline = Clock::now() + timeout;
    for (auto* group : {&apis_, &workers_}) {
      for (const auto& p : *group) {
        const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
            std::max(Clock::duration(0), deadline - Clock::now()));
        if (p->wait_listening(left) <= 0) {
          const auto status = p->exit_status();
          return ::testing::AssertionFailure()
                 << p->log_file().filename() << " did not start ("
                 << (status ? describe_wait_status(*status) : "still running") << "):\n"
                 << p->log();
        }
      }
    }
    return ::testing::AssertionSuccess();
  }

  ServiceProcess& api(size_t i) { return *apis_.at(i); }
  ServiceProcess& worker(size_t i) { return *workers_.at(i); }
  size_t workers() const { return workers_.size(); }

  // The first worker whose log shows job `id` started as attempt `attempt`; -1 when none (yet).
  int holder(const std::string& id, int attempt) {
    const std::string started = "job started, attempt " + std::to_string(attempt);
    for (size_t i = 0; i < workers_.size(); ++i) {
      if (count_job_lines(workers_[i]->log(), id, started) > 0) return int(i);
    }
    return -1;
  }

  // Every process's log, for failure messages and for lines any of them may write.
  std::string all_logs() {
    std::string out;
    for (auto* group : {&apis_, &workers_}) {
      for (const auto& p : *group) out += p->log();
    }
    return out;
  }

  const fs::path& dir() const { return dir_.path(); }

 private:
  std::unique_ptr<ServiceProcess> start(const std::string& name,
                                        const std::vector<std::string>& args) {
    return std::make_unique<ServiceProcess>(args, dir_.path() / (name + ".log"));
  }

  p3d::testing::TempDir dir_;  // first: removed after the processes are gone
  std::string store_;
  std::vector<std::unique_ptr<ServiceProcess>> apis_, workers_;
};

// Submits a job of the two test photos (their roles swapped when `swap`); its id, "" on failure.
std::string submit(httplib::Client& client, const std::string& params, bool swap = false) {
  const std::string a = read_file(kPhotos / "grace_hopper.jpg");
  const std::string b = read_file(kPhotos / "astronaut.png");
  auto res = client.Post("/v1/jobs", swap ? job_form(params, b, a) : job_form(params, a, b));
  EXPECT_TRUE(res) << (res ? "" : httplib::to_string(res.error()));
  if (!res) return "";
  EXPECT_EQ(res->status, 202) << res->body;
  return res->status == 202 ? body_of(res).value("id", "") : "";
}

bool have_photos() {
  return fs::exists(kPhotos / "grace_hopper.jpg") && fs::exists(kPhotos / "astronaut.png");
}

// Every case needs the test photos, and reports its time from its start.
class ClusterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!have_photos()) GTEST_SKIP() << "run deploy/install_test_data.sh";
  }
  const Clock::time_point test_start_ = Clock::now();
};

// Waits until job `id` is mid-job: running, computing (a stage reported; `stage` when given),
// and its worker known from the logs (*worker, -1 if it never was). Returns the job's last view.
json wait_computing(Cluster& cluster, httplib::Client& api, const std::string& id, int* worker,
                    const std::string& stage = "") {
  *worker = -1;
  return poll_job(
      api, id,
      [&](const json& job) {
        if (is_terminal(job)) return true;
        if (text(job, "state") != "running" || text(job, "stage").empty()) return false;
        if (!stage.empty() && text(job, "stage") != stage) return false;
        return (*worker = cluster.holder(id, 1)) >= 0;
      },
      120s);
}

// Submits a small job on `api` and waits until it computes on a known worker: its id, that
// worker and the job's view then, or a failure with the logs.
::testing::AssertionResult submit_and_wait_computing(Cluster& cluster, httplib::Client& api,
                                                     const std::string& params, std::string* id,
                                                     int* worker, json* running) {
  *id = submit(api, params);
  if (id->empty()) return ::testing::AssertionFailure() << "the submission failed";
  *running = wait_computing(cluster, api, *id, worker);
  if (*worker < 0) {
    return ::testing::AssertionFailure() << running->dump() << "\n" << cluster.all_logs();
  }
  return ::testing::AssertionSuccess();
}

TEST_F(ClusterTest, ThirtyJobsOverTwoReplicasAndThreeWorkersRunOnceAndServeEverywhere) {
  Cluster cluster;
  cluster.add_api("api-a");
  cluster.add_api("api-b");
  for (int i = 0; i < 3; ++i) cluster.add_worker("worker-" + std::to_string(i));
  ASSERT_TRUE(cluster.all_listening());
  const double startup_s = seconds_since(test_start_);
  const auto client_a = cluster.client(0), client_b = cluster.client(1);
  httplib::Client &a = *client_a, &b = *client_b;

  // Each worker's own health routes, on its health port.
  for (size_t w = 0; w < cluster.workers(); ++w) {
    httplib::Client health("127.0.0.1", cluster.worker(w).port());
    for (const char* route : {"/healthz", "/readyz", "/metrics"}) {
      auto res = health.Get(route);
      ASSERT_TRUE(res) << route;
      EXPECT_EQ(res->status, 200) << route << " of worker " << w << ": " << res->body;
    }
    auto jobs = health.Get("/v1/jobs");
    ASSERT_TRUE(jobs);
    EXPECT_EQ(jobs->status, 404) << "a worker has no API";
  }

  // 30 jobs, alternately to each replica, the photos' roles swapped every other pair.
  constexpr int kJobs = 30;
  const auto submit_start = Clock::now();
  std::vector<std::string> ids;
  for (int i = 0; i < kJobs; ++i) {
    ids.push_back(submit(i % 2 ? b : a, small_params(2, i + 1), (i / 2) % 2 == 1));
    ASSERT_FALSE(ids.back().empty()) << "job " << i;
  }
  const double submit_s = seconds_since(submit_start);

  std::map<std::string, json> done;
  const auto deadline = Clock::now() + 600s;
  while (done.size() < ids.size() && Clock::now() < deadline) {
    for (size_t i = 0; i < ids.size(); ++i) {
      if (done.count(ids[i])) continue;
      const json job = get_job(i % 2 ? a : b, ids[i]);  // from the replica it was not sent to
      if (is_terminal(job)) done[ids[i]] = job;
    }
    std::this_thread::sleep_for(250ms);
  }
  const double run_s = seconds_since(submit_start);
  ASSERT_EQ(done.size(), ids.size()) << "jobs still unfinished after 600 s\n" << cluster.all_logs();

  for (const std::string& id : ids) {
    EXPECT_EQ(done[id]["state"], "succeeded") << done[id].dump();
    EXPECT_EQ(done[id]["attempts"], 1) << done[id].dump();
  }
  // Both replicas list the same 30 jobs.
  const std::set<std::string> submitted(ids.begin(), ids.end());
  for (httplib::Client* c : {&a, &b}) {
    const json list = body_of(c->Get("/v1/jobs?state=succeeded&limit=100"));
    std::set<std::string> listed;
    for (const json& job : list["jobs"]) listed.insert(job["id"].get<std::string>());
    EXPECT_EQ(listed, submitted) << list.dump();
  }
  // Each job started and succeeded exactly once across the three workers; each worker took some.
  const auto all_worker_logs = [&] {
    std::string all;
    for (size_t w = 0; w < cluster.workers(); ++w) all += cluster.worker(w).log();
    return all;
  };
  for (const std::string& id : ids) await_job_lines(all_worker_logs, id, "job succeeded");
  std::vector<std::string> worker_logs;
  for (size_t w = 0; w < cluster.workers(); ++w) worker_logs.push_back(cluster.worker(w).log());
  std::vector<int> per_worker(cluster.workers(), 0);
  for (const std::string& id : ids) {
    int started = 0, succeeded = 0;
    for (size_t w = 0; w < worker_logs.size(); ++w) {
      const int here = count_job_lines(worker_logs[w], id, "job started");
      started += here;
      per_worker[w] += here;
      succeeded += count_job_lines(worker_logs[w], id, "job succeeded");
    }
    EXPECT_EQ(started, 1) << id;
    EXPECT_EQ(succeeded, 1) << id;
  }
  for (size_t w = 0; w < per_worker.size(); ++w) EXPECT_GE(per_worker[w], 1) << "worker " << w;

  // Every artifact of every job from both replicas: the same bytes, whose sha256 is the ETag
  // the job lists; If-None-Match on the other replica gives 304.
  const auto download_start = Clock::now();
  int64_t downloaded_bytes = 0, downloads = 0;
  const fs::path glb_dir = cluster.dir() / "glb";
  fs::create_directories(glb_dir);
  std::vector<std::string> glbs;
  for (size_t i = 0; i < ids.size(); ++i) {
    const std::string& id = ids[i];
    const json view_a = get_job(a, id), view_b = get_job(b, id);
    EXPECT_EQ(view_a, view_b) << "the replicas disagree about " << id;
    std::set<std::string> names;
    for (const json& artifact : view_a["artifacts"]) {
      const std::string name = artifact["name"], etag = artifact["etag"];
      names.insert(name);
      const std::string path = "/v1/jobs/" + id + "/artifacts/" + name;
      auto from_a = a.Get(path.c_str()), from_b = b.Get(path.c_str());
      ASSERT_TRUE(from_a && from_b) << path;
      ASSERT_EQ(from_a->status, 200) << path << " " << from_a->body;
      ASSERT_EQ(from_b->status, 200) << path << " " << from_b->body;
      EXPECT_TRUE(from_a->body == from_b->body) << path << ": the replicas serve other bytes";
      EXPECT_EQ(int64_t(from_a->body.size()), artifact["size"].get<int64_t>()) << path;
      EXPECT_EQ("\"" + core::sha256_hex(from_b->body).substr(0, 32) + "\"", etag) << path;
      EXPECT_EQ(from_a->get_header_value("ETag"), etag) << path;
      EXPECT_EQ(from_b->get_header_value("ETag"), etag) << path;
      EXPECT_EQ(from_b->get_header_value("Content-Type"), artifact["media_type"]) << path;
      downloaded_bytes += int64_t(from_a->body.size() + from_b->body.size());
      downloads += 2;
      if (name == "model.glb") {
        auto cached = (i % 2 ? a : b).Get(path.c_str(), {{"If-None-Match", etag}});
        ASSERT_TRUE(cached);
        EXPECT_EQ(cached->status, 304) << path;
        if (i < 2) {  // one submitted to each replica, downloaded from the other
          glbs.push_back((glb_dir / (id + ".glb")).string());
          std::ofstream(glbs.back(), std::ios::binary) << (i % 2 ? from_a : from_b)->body;
        }
      }
    }
    for (const char* name : {"model.glb", "texture.png", "texture_content.png", "views.png",
                             "views/0.png", "result.json", "landmarks.json"}) {
      EXPECT_TRUE(names.count(name)) << id << " has no " << name;
    }
  }
  const double download_s = seconds_since(download_start);
  ASSERT_EQ(glbs.size(), 2u);
  const auto validated =
      p3d::testing::run_process("node " + std::string(P3D_SOURCE_DIR) +
                                "/tests/node/gltf_validate.mjs " + glbs[0] + " " + glbs[1]);
  EXPECT_EQ(validated.status, 0) << validated.output;

  std::printf(
      "[cluster] 30 jobs, 2 API replicas, 3 workers: processes up in %.1f s, submitted in %.2f "
      "s, all succeeded %.1f s after the first submission (jobs per worker %d/%d/%d); %lld "
      "downloads (%.1f MiB) from both replicas in %.1f s; test %.1f s\n",
      startup_s, submit_s, run_s, per_worker[0], per_worker[1], per_worker[2],
      static_cast<long long>(downloads), double(downloaded_bytes) / (1 << 20), download_s,
      seconds_since(test_start_));
}

TEST_F(ClusterTest, WorkerKilledMidJobIsReplacedByAnotherWorker) {
  Cluster cluster;
  cluster.add_api_and_two_workers();
  ASSERT_TRUE(cluster.all_listening());
  const auto client = cluster.client(0);
  httplib::Client& api = *client;

  std::string id;
  int victim = -1;
  json running;
  ASSERT_TRUE(submit_and_wait_computing(cluster, api, small_params(12, 7), &id, &victim, &running));
  ASSERT_EQ(number(running, "attempts"), 1) << running.dump();
  const std::string stage_at_kill = text(running, "stage");
  const int survivor = 1 - victim;

  cluster.worker(victim).kill9();
  const auto killed = Clock::now();
  // Back in the queue once the lease (3 s, renewed every second) lapses; the idle worker may
  // claim it before a poll sees it queued.
  const json requeued = poll_job(
      api, id,
      [](const json& job) {
        return text(job, "state") == "queued" || number(job, "attempts") == 2;
      },
      30s, 10ms);
  const double requeue_s = seconds_since(killed);
  ASSERT_TRUE(text(requeued, "state") == "queued" || number(requeued, "attempts") == 2)
      << requeued.dump() << "\n"
      << cluster.all_logs();
  const json restarted = poll_job(
      api, id, [](const json& job) { return number(job, "attempts") == 2 || is_terminal(job); },
      30s, 10ms);
  const double restart_s = seconds_since(killed);
  const json job = poll_job(api, id, is_terminal, 180s, 100ms);
  const double finish_s = seconds_since(killed);

  ASSERT_EQ(text(job, "state"), "succeeded") << job.dump() << "\n" << cluster.all_logs();
  EXPECT_EQ(number(job, "attempts"), 2) << job.dump();
  EXPECT_EQ(number(restarted, "attempts"), 2) << restarted.dump();
  const auto survivor_log = [&] { return cluster.worker(survivor).log(); };
  EXPECT_EQ(await_job_lines(survivor_log, id, "job succeeded"), 1) << survivor_log();
  EXPECT_EQ(count_job_lines(survivor_log(), id, "job started, attempt 2"), 1) << survivor_log();
  // Whichever live process found the lapsed lease said so.
  const auto live_logs = [&] { return cluster.api(0).log() + survivor_log(); };
  EXPECT_EQ(await_job_lines(live_logs, id, "job of a lost worker requeued after attempt 1"), 1)
      << live_logs();
  // Not before the lease could have lapsed: at the kill it had been renewed within the last
  // second, so it held for at least another 2 s.
  EXPECT_GT(requeue_s, 1.0);
  EXPECT_LT(requeue_s, 10.0);

  std::printf(
      "[cluster] kill -9 of worker %d in stage %s: back in the queue after %.2f s (lease 3 s), "
      "running again on worker %d after %.2f s, succeeded with attempts %d after %.1f s; test "
      "%.1f s\n",
      victim, stage_at_kill.c_str(), requeue_s, survivor, restart_s, int(number(job, "attempts")),
      finish_s, seconds_since(test_start_));
}

// A DELETE accepted for a running job whose worker has just died (its lease still holds): when
// the lease lapses the job ends canceled, instead of going back to the queue and running again.
TEST_F(ClusterTest, CancelAcceptedForAJobOfADeadWorkerIsNotRunAgain) {
  Cluster cluster;
  cluster.add_api_and_two_workers();
  ASSERT_TRUE(cluster.all_listening());
  const auto client = cluster.client(0);
  httplib::Client& api = *client;

  std::string id;
  int victim = -1;
  json running;
  ASSERT_TRUE(
      submit_and_wait_computing(cluster, api, small_params(12, 11), &id, &victim, &running));
  const int idle = 1 - victim;
  cluster.worker(victim).kill9();
  const auto killed = Clock::now();
  auto res = api.Delete(("/v1/jobs/" + id).c_str());
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 202) << res->body;  // still running as far as the store knows
  EXPECT_EQ(body_of(res)["cancel_requested"], true) << res->body;

  const json job = poll_job(
      api, id,
      [](const json& job) {
        return is_terminal(job) || text(job, "state") == "queued" || number(job, "attempts") > 1;
      },
      30s, 10ms);
  const double canceled_s = seconds_since(killed);
  ASSERT_EQ(text(job, "state"), "canceled") << job.dump() << "\n" << cluster.all_logs();
  EXPECT_EQ(number(job, "attempts"), 1) << job.dump();
  EXPECT_GT(canceled_s, 1.0) << "before the lease could lapse";
  const auto live_logs = [&] { return cluster.api(0).log() + cluster.worker(idle).log(); };
  EXPECT_EQ(await_job_lines(live_logs, id, "job of a lost worker canceled"), 1) << live_logs();
  std::this_thread::sleep_for(1s);  // the idle worker had every chance to take it
  EXPECT_EQ(count_job_lines(cluster.worker(idle).log(), id, "job started"), 0);
  EXPECT_EQ(text(get_job(api, id), "state"), "canceled");
  auto model = api.Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str());
  ASSERT_TRUE(model);
  EXPECT_EQ(model->status, 404);

  std::printf(
      "[cluster] DELETE of a job whose worker was just killed: canceled %.2f s after the kill, "
      "when its lease lapsed (attempts %d, not run again); test %.1f s\n",
      canceled_s, int(number(job, "attempts")), seconds_since(test_start_));
}

TEST_F(ClusterTest, EventStreamResumesOnTheOtherReplicaAfterKill9WithLastEventId) {
  Cluster cluster;
  cluster.add_api("api-a");
  cluster.add_api("api-b");
  cluster.add_worker("worker");
  ASSERT_TRUE(cluster.all_listening());
  const auto client_b = cluster.client(1);
  httplib::Client& b = *client_b;

  const std::string id = submit(b, small_params(12, 3));
  ASSERT_FALSE(id.empty());
  const std::string events = "/v1/jobs/" + id + "/events";

  // Follow the job on replica A; once an event of the texture stage arrived (seconds of work
  // still ahead), kill A and keep reading until the connection breaks.
  httplib::Client a("127.0.0.1", cluster.api(0).port());
  a.set_read_timeout(30);
  SseParser first_parser;
  std::vector<SseEvent> before;
  bool killed = false;
  Clock::time_point killed_at;
  auto cut = a.Get(events.c_str(), [&](const char* data, size_t size) {
    for (SseEvent& e : first_parser.feed(data, size)) before.push_back(std::move(e));
    if (!killed && !before.empty() && text(before.back().data, "stage") == "texture") {
      cluster.api(0).kill9();
      killed = true;
      killed_at = Clock::now();
    }
    return true;
  });
  ASSERT_TRUE(killed) << describe(before);
  EXPECT_FALSE(cut) << "the stream ended normally although its server was killed\n"
                    << describe(before);
  ASSERT_FALSE(before.empty());
  int64_t last_id = -1;
  for (const SseEvent& e : before) {
    EXPECT_GT(e.id, last_id) << describe(before);
    last_id = std::max(last_id, e.id);
  }
  EXPECT_FALSE(is_terminal(before.back().data)) << describe(before);

  // Reconnect to B with the last id seen: the rest, and only the rest, up to the end.
  const auto reconnect = Clock::now();
  SseParser second_parser;
  std::vector<SseEvent> after;
  double first_event_s = -1;
  auto rest = b.Get(events.c_str(), {{"Last-Event-ID", std::to_string(last_id)}},
                    [&](const char* data, size_t size) {
                      for (SseEvent& e : second_parser.feed(data, size)) {
                        if (first_event_s < 0) first_event_s = seconds_since(reconnect);
                        after.push_back(std::move(e));
                      }
                      return after.size() < 10000;
                    });
  ASSERT_TRUE(rest) << httplib::to_string(rest.error()) << "\n" << describe(after);
  EXPECT_EQ(rest->status, 200);
  ASSERT_FALSE(after.empty());
  int64_t previous = last_id;
  int progress_events = 0;
  for (const SseEvent& e : after) {
    EXPECT_GT(e.id, previous) << "last id before reconnecting " << last_id << "\n"
                              << describe(after);
    previous = e.id;
    progress_events += e.event == "progress";
  }
  EXPECT_GE(progress_events, 1) << describe(after);  // the job was still running
  EXPECT_EQ(after.back().event, "state") << describe(after);
  EXPECT_EQ(text(after.back().data, "state"), "succeeded") << describe(after);
  EXPECT_EQ(number(after.back().data, "attempts"), 1) << describe(after);

  // Resuming from the last event of a finished job gives nothing more; from the one before, the
  // final event alone.
  const int64_t final_id = after.back().id;
  for (const int64_t resume : {final_id, final_id - 1}) {
    SseParser parser;
    std::vector<SseEvent> got;
    auto res = b.Get(events.c_str(), {{"Last-Event-ID", std::to_string(resume)}},
                     [&](const char* data, size_t size) {
                       for (SseEvent& e : parser.feed(data, size)) got.push_back(std::move(e));
                       return true;
                     });
    ASSERT_TRUE(res);
    EXPECT_EQ(got.size(), resume == final_id ? 0u : 1u) << "Last-Event-ID " << resume << "\n"
                                                        << describe(got);
    if (!got.empty()) {
      EXPECT_EQ(got[0].id, final_id);
    }
  }

  std::printf(
      "[cluster] kill -9 of replica A after %zu events (last id %lld, stage %s): replica B "
      "resumed with its first event after %.3f s, %zu events (%d progress, ids %lld..%lld) to "
      "state succeeded %.1f s after the kill; test %.1f s\n",
      before.size(), static_cast<long long>(last_id), text(before.back().data, "stage").c_str(),
      first_event_s, after.size(), progress_events, static_cast<long long>(after.front().id),
      static_cast<long long>(after.back().id), seconds_since(killed_at),
      seconds_since(test_start_));
}

TEST_F(ClusterTest, CancelThroughTheOtherReplicaStopsTheJobWithinTwoSeconds) {
  Cluster cluster;
  cluster.add_api("api-a");
  cluster.add_worker("worker-beside-a");
  cluster.add_api("api-b");
  ASSERT_TRUE(cluster.all_listening());
  const auto client_a = cluster.client(0), client_b = cluster.client(1);
  httplib::Client &a = *client_a, &b = *client_b;

  // A long job, canceled in its texture iterations (where the pipeline looks at its cancel
  // flag every iteration).
  const std::string id = submit(a, small_params(40, 5));
  ASSERT_FALSE(id.empty());
  const json running = poll_job(
      a, id, [](const json& job) { return is_terminal(job) || text(job, "stage") == "texture"; },
      120s);
  ASSERT_EQ(text(running, "state"), "running") << running.dump();
  ASSERT_EQ(text(running, "stage"), "texture") << running.dump();

  const auto asked = Clock::now();
  auto res = b.Delete(("/v1/jobs/" + id).c_str());
  const double delete_s = seconds_since(asked);
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 202) << res->body;
  const json flagged = body_of(res);  // still running and flagged, or already stopped
  EXPECT_TRUE(flagged["cancel_requested"] == true || text(flagged, "state") == "canceled")
      << res->body;
  const json canceled = poll_job(
      b, id, [](const json& job) { return is_terminal(job); }, 20s, 5ms);
  const double cancel_s = seconds_since(asked);
  ASSERT_EQ(text(canceled, "state"), "canceled") << canceled.dump() << "\n" << cluster.all_logs();
  EXPECT_LT(cancel_s, 2.0) << "DELETE on B to state canceled";
  EXPECT_EQ(number(canceled, "attempts"), 1);
  EXPECT_EQ(text(get_job(a, id), "state"), "canceled");
  auto model = a.Get(("/v1/jobs/" + id + "/artifacts/model.glb").c_str());
  ASSERT_TRUE(model);
  EXPECT_EQ(model->status, 404);
  const auto worker_log = [&] { return cluster.worker(0).log(); };
  EXPECT_EQ(await_job_lines(worker_log, id, "running job canceled"), 1) << worker_log();

  // The worker is free again: the next job, through B, runs on it and succeeds.
  const auto next_start = Clock::now();
  const std::string next = submit(b, small_params(2, 6));
  ASSERT_FALSE(next.empty());
  const json after = poll_job(b, next, is_terminal, 180s, 100ms);
  const double next_s = seconds_since(next_start);
  EXPECT_EQ(text(after, "state"), "succeeded") << after.dump() << "\n" << cluster.all_logs();
  EXPECT_EQ(number(after, "attempts"), 1);
  EXPECT_EQ(await_job_lines(worker_log, next, "job succeeded"), 1) << worker_log();

  std::printf(
      "[cluster] cancel through replica B of a job running on the worker beside A: DELETE "
      "answered in %.3f s, state canceled %.3f s after it was sent (limit 2 s); the next job "
      "succeeded on the same worker in %.1f s; test %.1f s\n",
      delete_s, cancel_s, next_s, seconds_since(test_start_));
}

TEST_F(ClusterTest, SigtermDrainRequeuesTheJobForAnotherWorkerWithoutCountingTheAttempt) {
  Cluster cluster;
  cluster.add_api_and_two_workers({"--shutdown-grace", "1s"});
  ASSERT_TRUE(cluster.all_listening());
  const auto client = cluster.client(0);
  httplib::Client& api = *client;

  // In its texture iterations, ~8 s of work ahead: more than the 1 s grace.
  const std::string id = submit(api, small_params(16, 9));
  ASSERT_FALSE(id.empty());
  int draining = -1;
  const json running = wait_computing(cluster, api, id, &draining, "texture");
  ASSERT_GE(draining, 0) << running.dump() << "\n" << cluster.all_logs();
  ASSERT_EQ(text(running, "state"), "running") << running.dump();
  const int other = 1 - draining;

  ServiceProcess& stopped = cluster.worker(draining);
  stopped.signal(SIGTERM);
  const auto signaled = Clock::now();
  const auto status = stopped.wait_exit(30s);
  const double exit_s = seconds_since(signaled);
  ASSERT_TRUE(status) << "the worker still runs 30 s after SIGTERM\n" << stopped.log();
  EXPECT_TRUE(WIFEXITED(*status) && WEXITSTATUS(*status) == 0)
      << describe_wait_status(*status) << "\n"
      << stopped.log();
  EXPECT_GE(exit_s, 0.9) << "the running job did not get its grace period";
  const std::string stopped_log = stopped.log();
  EXPECT_EQ(count_job_lines(stopped_log, id, "job requeued by shutdown"), 1) << stopped_log;
  EXPECT_EQ(count_job_lines(stopped_log, id, "job succeeded"), 0) << stopped_log;

  // The other worker takes it at once: release notifies the queue.
  const auto other_log = [&] { return cluster.worker(other).log(); };
  EXPECT_EQ(await_job_lines(other_log, id, "job started, attempt 1", 30s), 1) << other_log();
  const double restart_s = seconds_since(signaled);
  const json job = poll_job(api, id, is_terminal, 180s, 100ms);
  const double finish_s = seconds_since(signaled);
  ASSERT_EQ(text(job, "state"), "succeeded") << job.dump() << "\n" << cluster.all_logs();
  EXPECT_EQ(number(job, "attempts"), 1) << "the cut-short attempt was counted: " << job.dump();
  EXPECT_EQ(await_job_lines(other_log, id, "job succeeded"), 1) << other_log();
  EXPECT_LT(restart_s, 10.0) << "the requeued job waited for a worker";

  std::printf(
      "[cluster] SIGTERM to worker %d in stage texture (--shutdown-grace 1s): it exited %s "
      "after %.2f s, the job started again on worker %d %.2f s after the signal and succeeded "
      "with attempts %d after %.1f s; test %.1f s\n",
      draining, describe_wait_status(*status).c_str(), exit_s, other, restart_s,
      int(number(job, "attempts")), finish_s, seconds_since(test_start_));
}

}  // namespace
}  // namespace p3d::server
