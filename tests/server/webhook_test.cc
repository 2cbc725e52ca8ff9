// Webhooks and `Prefer: wait` of the service, in both store modes (SQLite, and PostgreSQL on the
// suite's server: the ctest fixture "postgres"), with the fake job standing in for the pipeline.
// Every call is checked by a real receiver process, tests/node/webhook_receiver.mjs, that
// verifies signatures with the Standard Webhooks reference library (npm standardwebhooks), not
// with the server's code. All traffic stays on 127.0.0.1, which the server calls only because
// the tests name it in --webhook-allow-hosts.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <iostream>
#include <thread>

#include "proto/error.h"
#include "proto/http_url.h"
#include "server/config.h"
#include "server/server.h"
#include "server/webhooks/webhook_deliverer.h"
#include "server/webhooks/webhook_destination.h"
#include "server/webhooks/webhook_signature.h"
#include "tests/server/fake_job.h"
#include "tests/server/server_support.h"
#include "tests/support/test_postgres.h"

namespace p3d::server {
namespace {

using nlohmann::json;
using p3d::testing::body_of;
using p3d::testing::job_form;
using p3d::testing::wait_finished;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Two secrets as in a rotation: the server signs with both, the receiver knows only the new one.
const std::string kOldSecret =
    "whsec_" + std::string("b2xkLXNlY3JldC1vbGQtc2VjcmV0LW9sZC1zZWNyZXQ=");
const std::string kNewSecret = "whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw";

// --- pieces ---------------------------------------------------------------------------------

// The example of the Standard Webhooks specification, which the npm reference library also
// gives for these inputs.
TEST(WebhookSignatureTest, MatchesTheSpecificationsExample) {
  const WebhookSigner signer({"whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"});
  EXPECT_EQ(signer.signature("msg_p5jXN8AQM9LWM0D4loKWxJek", 1614265330, R"({"test": 2432232314})"),
            "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE=");
  // Rotation: one signature per secret, space-separated, the first secret's first.
  const WebhookSigner both({kOldSecret, "MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw"});
  const std::string header =
      both.signature("msg_p5jXN8AQM9LWM0D4loKWxJek", 1614265330, R"({"test": 2432232314})");
  EXPECT_EQ(header.substr(header.find(' ') + 1), "v1,g0hM9SsE+OTPJTGt/tmIKtSyZlE3uFJELVlNIOLJ1OE=");
  EXPECT_EQ(header.rfind("v1,", 0), 0u);
}

TEST(WebhookSignatureTest, SecretsAreBase64OfEnoughBytes) {
  EXPECT_EQ(decode_webhook_secret("whsec_MfKQ9r8GKYqrTwjUPD8ILPZIo2LaLaSw", "x").size(), 24u);
  EXPECT_EQ(decode_webhook_secret(kOldSecret, "x"), "old-secret-old-secret-old-secret");
  EXPECT_THROW(decode_webhook_secret("whsec_c2hvcnQ=", "x"), Error);  // 5 bytes
  EXPECT_THROW(decode_webhook_secret("whsec_not base64 at all!", "x"), Error);
  EXPECT_THROW(decode_webhook_secret("", "x"), Error);
  EXPECT_THROW(decode_webhook_secret("whsec_====", "x"), Error);
}

TEST(WebhookDestinationTest, InternalAddresses) {
  for (const char* internal : {"127.0.0.1",
                               "127.8.9.10",
                               "10.1.2.3",
                               "172.16.0.1",
                               "172.31.255.255",
                               "192.168.1.1",
                               "169.254.169.254",
                               "100.100.100.200",
                               "0.0.0.0",
                               "224.0.0.1",
                               "255.255.255.255",
                               "::1",
                               "::",
                               "fe80::1",
                               "fd00:ec2::254",
                               "fc00::1",
                               "::ffff:127.0.0.1",
                               "::ffff:10.0.0.1",
                               "64:ff9b::a9fe:a9fe",
                               "ff02::1"}) {
    EXPECT_TRUE(is_internal_address(internal)) << internal;
  }
  for (const char* external : {"8.8.8.8", "1.1.1.1", "172.32.0.1", "192.169.0.1", "100.128.0.1",
                               "2001:4860::8888", "::ffff:8.8.8.8", "not an address"}) {
    EXPECT_FALSE(is_internal_address(external)) << external;
  }
}

TEST(WebhookDestinationTest, UrlsAreParsedStrictly) {
  const HttpUrl url = parse_http_url("HTTPS://Hooks.Example:8443/a/b?x=1", "webhook");
  EXPECT_EQ(url.scheme, "https");
  EXPECT_EQ(url.host, "hooks.example");
  EXPECT_EQ(url.port, 8443);
  EXPECT_EQ(url.target, "/a/b?x=1");
  const HttpUrl v6 = parse_http_url("http://[::1]/", "webhook");
  EXPECT_EQ(v6.host, "::1");
  EXPECT_EQ(v6.port, 80);
  EXPECT_EQ(parse_http_url("http://h.example?q", "webhook").target, "/?q");
  for (const char* bad :
       {"ftp://h.example/", "http://", "http://user:pw@h.example/", "http://h.example/#frag",
        "http://h.example:0/", "http://h.example:99999/", "http://h.example:/",
        "http://h .example/", "http://[::1/", "http://h_x.example/", "h.example/hook"}) {
    try {
      parse_http_url(bad, "webhook");
      ADD_FAILURE() << bad << " was accepted";
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).rfind("webhook: ", 0), 0u) << e.what();
    }
  }
}

TEST(WebhookRetryTest, BackoffDoublesToTenMinutesForAboutAnHour) {
  EXPECT_EQ(webhook_retry_delay_ms(1, 0.5), 1000);
  EXPECT_EQ(webhook_retry_delay_ms(2, 0.5), 2000);
  EXPECT_EQ(webhook_retry_delay_ms(5, 0.5), 16000);
  EXPECT_EQ(webhook_retry_delay_ms(13, 0.5), 600000);
  EXPECT_EQ(webhook_retry_delay_ms(1, 0.0), 800);  // jitter spreads retries over +-20 %
  EXPECT_EQ(webhook_retry_delay_ms(1, 0.999), 1199);
  int64_t total = 0;
  int attempts = 1;
  while (const auto delay = webhook_retry_delay_ms(attempts, 0.5)) total += *delay, ++attempts;
  EXPECT_EQ(attempts, kWebhookAttempts);
  EXPECT_GT(total, 50 * 60 * 1000);
  EXPECT_LT(total, 70 * 60 * 1000);
}

// --- the receiver ---------------------------------------------------------------------------

// tests/node/webhook_receiver.mjs as a child process that dies with its object (and with this
// process).
class Receiver {
 public:
  Receiver(const std::string& secret, const fs::path& dir) {
    const fs::path port_file = dir / "receiver.port";
    const std::string script = std::string(P3D_SOURCE_DIR) + "/tests/node/webhook_receiver.mjs";
    const std::string node = P3D_NODE;
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != parent) _exit(126);
      execl(node.c_str(), node.c_str(), script.c_str(), secret.c_str(), port_file.c_str(),
            static_cast<char*>(nullptr));
      _exit(127);
    }
    for (int i = 0; i < 500 && !fs::exists(port_file); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::ifstream(port_file) >> port_;
    client_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
  }
  ~Receiver() {
    kill(pid_, SIGKILL);
    waitpid(pid_, nullptr, 0);
  }
  int port() const { return port_; }
  std::string url(const std::string& path = "/hook") const {
    return "http://127.0.0.1:" + std::to_string(port_) + path;
  }
  void mode(const std::string& mode) { ASSERT_TRUE(client_->Put(("/mode/" + mode).c_str())); }
  json received() { return body_of(client_->Get("/received")); }
  // The calls answered 200, once at least `n` of them have come (or after `timeout`).
  json wait_delivered(size_t n, std::chrono::seconds timeout = std::chrono::seconds(30)) {
    const auto until = Clock::now() + timeout;
    json ok = json::array();
    while (Clock::now() < until) {
      ok = json::array();
      for (const json& call : received()) {
        if (call["status"] == 200) ok.push_back(call);
      }
      if (ok.size() >= n) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return ok;
  }

 private:
  pid_t pid_ = -1;
  int port_ = 0;
  std::unique_ptr<httplib::Client> client_;
};

// What a call reports, from its body (the job resource): start, output or completed.
std::string event_of(const json& call) {
  const json& job = call["body"];
  if (job["state"] != "running") return "completed";
  return job["live"].is_object() && !job["live"]["pictures"].empty() ? "output" : "start";
}

// A job that shows two live pictures, then succeeds: one "output" event per picture.
JobOutcome picture_job(const JobInput& input, const ProgressFn& progress,
                       const std::atomic<bool>& cancel) {
  const int pause_ms = input.params.iterations > 0 ? input.params.iterations : 20;
  for (int i = 1; i <= 2; ++i) {
    if (cancel) throw Error(ErrorCode::kCanceled, "canceled");
    testing::write_text(input.output_dir / "preview.png", "preview " + std::to_string(i));
    JobProgress p;
    p.stage = "texture";
    p.step = i;
    p.steps = 2;
    p.fraction = 0.4 * i;
    p.pictures = {{"preview.png", i}};
    p.pictures_written = i;
    progress(p);
    std::this_thread::sleep_for(std::chrono::milliseconds(pause_ms));
  }
  testing::write_text(input.output_dir / "model.glb", "glTF fake");
  JobOutcome outcome;
  outcome.artifacts = {"model.glb", "preview.png"};
  return outcome;
}

class WebhookTest : public ::testing::TestWithParam<std::string> {
 protected:
  void SetUp() override {
    if (std::string(P3D_NODE).empty()) GTEST_SKIP() << "no node: the receiver cannot run";
    if (!fs::exists(fs::path(P3D_SOURCE_DIR) / "tests/node/node_modules/standardwebhooks")) {
      GTEST_SKIP() << "tests/node is not installed (deploy/test.sh installs it)";
    }
    store_ = GetParam() == "sqlite" ? "sqlite" : testing::fresh_postgres_database();
  }

  ServerConfig config(const std::function<void(ServerConfig&)>& adjust = {}) {
    ServerConfig c;
    c.port = 0;
    c.data_dir = dir_.path() / "data";
    c.store = store_;
    c.workers = 1;
    c.worker_threads = 1;
    c.shutdown_grace_s = 2;
    c.webhook_secrets = {kOldSecret, kNewSecret};
    c.webhook_allow_hosts = {"127.0.0.1"};
    if (adjust) adjust(c);
    return c;
  }

  void start(const std::function<void(ServerConfig&)>& adjust = {}, JobFn fn = picture_job) {
    server_ = std::make_unique<Server>(config(adjust), std::move(fn), [] {});
    server_->start();
    client_ = std::make_unique<httplib::Client>("127.0.0.1", server_->port());
    client_->set_read_timeout(70);
  }

  std::string submit(const json& params) {
    auto res = client_->Post("/v1/jobs", job_form(params.dump()));
    EXPECT_TRUE(res);
    if (!res) return "";
    EXPECT_EQ(res->status, 202) << res->body;
    return body_of(res).value("id", "");
  }

  // The counter `name` of /metrics once it reads `want` (the receiver may see a call a moment
  // before the sender counts it), or its value after 5 s.
  double metric(const std::string& name, double want) {
    double value = -1;
    for (int i = 0; i < 100; ++i) {
      auto res = client_->Get("/metrics");
      const std::string text = res ? res->body : "";
      const size_t at = text.find("\n" + name + " ");
      value = at == std::string::npos ? -1 : std::stod(text.substr(at + name.size() + 2));
      if (value == want) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return value;
  }

  testing::TempDir dir_;
  std::string store_;
  std::unique_ptr<Server> server_;
  std::unique_ptr<httplib::Client> client_;
};

// Signed calls that the reference library verifies with the newer of two rotated secrets, one
// per event the filter asks for, in the job's order, each body the job resource as GET shows it.
TEST_P(WebhookTest, SignedCallsFollowTheEventsFilter) {
  Receiver receiver(kNewSecret, dir_.path());
  start();
  const std::string all = submit({{"webhook", receiver.url("/all?k=1")},
                                  {"webhook_events_filter", {"completed", "start", "output"}}});
  const std::string ends = submit(
      {{"webhook", receiver.url("/ends")}, {"webhook_events_filter", {"start", "completed"}}});
  const std::string plain = submit({{"webhook", receiver.url("/default")}});
  const std::string none = submit({{"seed", 1}});
  for (const std::string& id : {all, ends, plain, none}) {
    EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  }
  const json calls = receiver.wait_delivered(4 + 2 + 3);
  std::map<std::string, std::vector<std::string>> events;
  std::set<std::string> ids;
  for (const json& call : calls) {
    EXPECT_TRUE(call["verified"]) << call["error"];
    EXPECT_FALSE(call["verified_with_other_secret"]);
    EXPECT_EQ(call["method"], "POST");
    EXPECT_TRUE(ids.insert(call["id"].get<std::string>()).second) << "one call per event";
    events[call["body"]["id"]].push_back(event_of(call));
    if (event_of(call) == "completed") {
      // The job has not changed since: the body is what GET returns, byte for byte.
      auto res = client_->Get(("/v1/jobs/" + call["body"]["id"].get<std::string>()).c_str());
      ASSERT_TRUE(res);
      EXPECT_EQ(call["raw"], res->body);
    }
  }
  // How long after a job ended its "completed" call arrived (printed, not a limit).
  double slowest_ms = 0;
  for (const json& call : calls) {
    if (call["ms_after_finish"].is_number()) {
      slowest_ms = std::max(slowest_ms, call["ms_after_finish"].get<double>());
    }
  }
  std::cout << "completed calls arrived at most " << slowest_ms << " ms after the job ended\n";
  EXPECT_EQ(events[all], (std::vector<std::string>{"start", "output", "output", "completed"}));
  EXPECT_EQ(events[ends], (std::vector<std::string>{"start", "completed"}));
  EXPECT_EQ(events[plain], (std::vector<std::string>{"output", "output", "completed"}));
  EXPECT_EQ(events.count(none), 0u);
  EXPECT_EQ(calls.size(), 9u);
  for (const json& call : calls) {
    if (call["body"]["id"] == all) {
      EXPECT_EQ(call["path"], "/all?k=1");
    }
  }
  // The params keep the normal form of the filter; the job resource shows them.
  auto res = client_->Get(("/v1/jobs/" + all).c_str());
  EXPECT_EQ(body_of(res)["params"]["webhook_events_filter"],
            json({"start", "output", "completed"}));
  EXPECT_EQ(metric("portrait3d_webhook_deliveries_total", 9), 9);
  EXPECT_EQ(metric("portrait3d_webhook_failures_total", 0), 0);
}

// A receiver that answers 500 twice gets the same call (same webhook-id, signed afresh) until it
// answers 200; /metrics counts the retries.
TEST_P(WebhookTest, RetriesUntilTheReceiverAnswers) {
  Receiver receiver(kNewSecret, dir_.path());
  receiver.mode("fail-first/2");
  start();
  const std::string id =
      submit({{"webhook", receiver.url()}, {"webhook_events_filter", {"completed"}}});
  EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  const json delivered = receiver.wait_delivered(1);
  ASSERT_EQ(delivered.size(), 1u);
  const json calls = receiver.received();
  ASSERT_EQ(calls.size(), 3u);
  for (const json& call : calls) {
    EXPECT_EQ(call["id"], delivered[0]["id"]);
    EXPECT_TRUE(call["verified"]) << call["error"];
    EXPECT_EQ(call["raw"], delivered[0]["raw"]);
  }
  EXPECT_EQ(calls[0]["status"], 500);
  EXPECT_EQ(calls[1]["status"], 500);
  EXPECT_EQ(metric("portrait3d_webhook_retries_total", 2), 2);
  EXPECT_EQ(metric("portrait3d_webhook_deliveries_total", 1), 1);
}

// A delivery still failing when the server stops is delivered by the next server on the store.
TEST_P(WebhookTest, PendingDeliveryIsDeliveredAfterARestart) {
  Receiver receiver(kNewSecret, dir_.path());
  receiver.mode("down");
  start();
  const std::string id =
      submit({{"webhook", receiver.url()}, {"webhook_events_filter", {"completed"}}});
  EXPECT_EQ(wait_finished(*client_, id)["state"], "succeeded");
  for (int i = 0; i < 200 && receiver.received().empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_FALSE(receiver.received().empty());
  EXPECT_TRUE(server_->shutdown());
  server_.reset();
  const size_t attempts_before = receiver.received().size();
  receiver.mode("up");
  std::this_thread::sleep_for(std::chrono::seconds(2));
  EXPECT_EQ(receiver.received().size(), attempts_before) << "no server runs";
  start();
  const json delivered = receiver.wait_delivered(1);
  ASSERT_EQ(delivered.size(), 1u);
  EXPECT_EQ(delivered[0]["body"]["id"], id);
  EXPECT_EQ(delivered[0]["id"], receiver.received()[0]["id"]);
  EXPECT_TRUE(delivered[0]["verified"]);
}

// URLs the server must not call are refused at submission, naming the field, and so is a
// webhook on a server that has no secret to sign with.
TEST_P(WebhookTest, InternalAndUnsignableWebhooksAreRefused) {
  start([](ServerConfig& c) { c.webhook_allow_hosts.clear(); });
  for (const char* url :
       {"http://127.0.0.1:9/hook", "http://localhost:9/hook", "http://10.0.0.8/hook",
        "http://192.168.1.20/hook", "http://169.254.169.254/latest/meta-data",
        "http://[::1]:9/hook", "http://[fd00:ec2::254]/", "http://[::ffff:172.17.0.1]/",
        "http://0.0.0.0:9/", "ftp://files.example/hook", "http://h.example/#x"}) {
    auto res = client_->Post("/v1/jobs", job_form(json({{"webhook", url}}).dump()));
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 422) << url;
    EXPECT_EQ(body_of(res)["code"], "invalid_argument") << url;
    EXPECT_EQ(body_of(res)["field"], "webhook") << url << " " << res->body;
  }
  auto filter_only =
      client_->Post("/v1/jobs", job_form(json({{"webhook_events_filter", {"start"}}}).dump()));
  EXPECT_EQ(body_of(filter_only)["field"], "webhook_events_filter");
  server_.reset();
  start([](ServerConfig& c) { c.webhook_secrets.clear(); });
  auto unsigned_call =
      client_->Post("/v1/jobs", job_form(json({{"webhook", "http://127.0.0.1:9/"}}).dump()));
  ASSERT_TRUE(unsigned_call);
  EXPECT_EQ(unsigned_call->status, 422);
  EXPECT_EQ(body_of(unsigned_call)["field"], "webhook");
  EXPECT_EQ(body_of(client_->Get("/v1/jobs"))["jobs"].size(), 0u) << "nothing was accepted";
}

// Prefer: wait=N answers 201 with the ended job when it ends in time, else the usual 202.
TEST_P(WebhookTest, PreferWaitAnswersWithTheFinishedJob) {
  start({}, testing::fake_job);
  const auto t0 = Clock::now();
  auto quick = client_->Post("/v1/jobs", {{"Prefer", "respond-async, wait=20"}}, job_form());
  ASSERT_TRUE(quick);
  EXPECT_EQ(quick->status, 201) << quick->body;
  EXPECT_EQ(quick->get_header_value("Preference-Applied"), "wait=20");
  EXPECT_EQ(body_of(quick)["state"], "succeeded");
  EXPECT_FALSE(body_of(quick)["artifacts"].empty());
  EXPECT_LT(Clock::now() - t0, std::chrono::seconds(10));
  // A failed job has ended too.
  auto failed = client_->Post("/v1/jobs", {{"Prefer", "wait=20"}}, job_form(R"({"seed": 13})"));
  ASSERT_TRUE(failed);
  EXPECT_EQ(failed->status, 201);
  EXPECT_EQ(body_of(failed)["error"]["code"], "no_face");

  const auto t1 = Clock::now();
  // 200 steps of 20 ms: 4 s, longer than the wait.
  auto slow = client_->Post("/v1/jobs", {{"Prefer", "wait=1"}}, job_form(R"({"iterations": 200})"));
  const auto waited = Clock::now() - t1;
  ASSERT_TRUE(slow);
  EXPECT_EQ(slow->status, 202) << slow->body;
  EXPECT_EQ(slow->get_header_value("Preference-Applied"), "wait=1");
  EXPECT_NE(body_of(slow)["state"], "succeeded");
  EXPECT_GE(waited, std::chrono::milliseconds(950));
  EXPECT_LT(waited, std::chrono::seconds(3));
  // Without the preference nothing waits; a wait over 60 s is cut to 60.
  auto plain = client_->Post("/v1/jobs", job_form());
  ASSERT_TRUE(plain);
  EXPECT_EQ(plain->status, 202);
  EXPECT_FALSE(plain->has_header("Preference-Applied"));
  auto capped = client_->Post("/v1/jobs", {{"Prefer", "wait=3600"}}, job_form());
  ASSERT_TRUE(capped);
  EXPECT_EQ(capped->get_header_value("Preference-Applied"), "wait=60");
  EXPECT_EQ(capped->status, 201);
}

INSTANTIATE_TEST_SUITE_P(Stores, WebhookTest, ::testing::Values("sqlite", "postgresql"),
                         [](const auto& info) { return info.param; });

}  // namespace
}  // namespace p3d::server
