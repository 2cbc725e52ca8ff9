#include "server/server.h"

#include <httplib.h>
#include <sys/socket.h>

#include <spdlog/spdlog.h>

#include "proto/error.h"
#include "server/http_api.h"
#include "server/job_runner.h"
#include "server/metrics.h"
#include "server/store/job_store.h"
#include "server/webhooks/webhook_deliverer.h"
#include "server/webhooks/webhook_signature.h"

namespace p3d::server {

Server::Server(ServerConfig config, JobFn job_fn, std::function<void()> readiness, Role role)
    : config_(std::move(config)),
      job_fn_(std::move(job_fn)),
      readiness_(std::move(readiness)),
      role_(role) {}

Server::~Server() {
  shutdown();
}

void Server::start() {
  std::filesystem::create_directories(config_.data_dir);
  const bool shared = is_shared_store(config_.store);
  if (role_ == Role::kWorker && !shared) {
    throw Error(ErrorCode::kInvalidArgument,
                "--store: a worker process needs a shared store (postgresql://...); with the "
                "embedded store, `serve` runs the workers");
  }
  if (role_ == Role::kApi && !shared && config_.workers == 0) {
    spdlog::warn(
        "--workers 0 with the embedded store: jobs are queued but nothing runs them "
        "until a serve with workers opens this data dir");
  }
  // Enough that no thread waits for a connection: the job threads (workers, heartbeat, janitor),
  // the two webhook senders and, serving the API, half the HTTP threads (a request holds one for
  // well under its time).
  const int connections =
      config_.workers + 4 + (role_ == Role::kWorker ? 0 : config_.http_threads / 2);
  store_ = open_job_store(config_.store, config_.data_dir, connections);
  metrics_ = std::make_unique<Metrics>();
  RunnerOptions options;
  options.workers = config_.workers;
  options.worker_threads = config_.worker_threads;
  options.queue_size = config_.queue_size;
  options.max_attempts = config_.max_attempts;
  options.retention_s = config_.retention_s;
  options.lease_s = config_.lease_s;
  options.exclusive_store = !shared;
  options.video_limits = config_.video;
  runner_ = std::make_unique<JobRunner>(*store_, job_fn_, options, *metrics_);
  runner_->start();
  // Every process delivers the outbox, so it drains while any of them lives.
  if (!config_.webhook_secrets.empty()) {
    signer_ = std::make_unique<WebhookSigner>(config_.webhook_secrets);
    deliverer_ = std::make_unique<WebhookDeliverer>(*store_, *signer_, config_.webhook_allow_hosts,
                                                    runner_->worker_name(), *metrics_);
    deliverer_->start();
  }

  http_ = std::make_unique<httplib::Server>();
  const size_t threads = size_t(config_.http_threads);
  http_->new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  const auto timeout = std::chrono::milliseconds(int64_t(config_.request_timeout_s * 1000));
  http_->set_read_timeout(timeout);
  http_->set_write_timeout(timeout);
  http_->set_keep_alive_timeout(5);
  // A response goes out in more than one send (headers, then body); with Nagle's algorithm the
  // second waits for the client's delayed ACK, ~40 ms on every reused connection.
  http_->set_tcp_nodelay(true);
  // Each part is checked against its own limit; this bounds the whole body.
  http_->set_payload_max_length(size_t(max_request_bytes(config_)));
  context_.reset(new ApiContext{config_, *store_, *runner_, *metrics_, readiness_});
  register_routes(*http_, *context_, role_ == Role::kApi ? Routes::kApi : Routes::kHealth);
  const std::string host = role_ == Role::kApi ? config_.host : config_.health_host;
  const int wanted_port = role_ == Role::kApi ? config_.port : config_.health_port;

  // httplib listens with a backlog of 5, which drops connections of a burst of clients;
  // keep the socket's default options and deepen the backlog once it is bound.
  int listen_socket = -1;
  http_->set_socket_options([&listen_socket](socket_t sock) {
    httplib::default_socket_options(sock);
    listen_socket = sock;
  });
  if (wanted_port == 0) {
    port_ = http_->bind_to_any_port(host);
  } else if (http_->bind_to_port(host, wanted_port)) {
    port_ = wanted_port;
  } else {
    port_ = -1;
  }
  if (port_ <= 0) {
    runner_->shutdown(std::chrono::milliseconds(0));
    if (deliverer_) deliverer_->stop();
    throw Error(ErrorCode::kUnavailable, "cannot listen on " + host + ":" +
                                             std::to_string(wanted_port) +
                                             " (address in use or not local?)");
  }
  if (listen_socket >= 0) ::listen(listen_socket, SOMAXCONN);
  http_thread_ = std::thread([this] { http_->listen_after_bind(); });
  spdlog::info("listening on http://{}:{}{} with {} workers x {} threads, store {}", host, port_,
               role_ == Role::kApi ? "" : " (worker health)", config_.workers,
               config_.worker_threads, shared ? "postgresql" : config_.data_dir.string());
}

bool Server::shutdown() {
  if (stopped_ || !runner_) return true;
  stopped_ = true;
  spdlog::info("shutting down: no new jobs; running jobs get {} s", config_.shutdown_grace_s);
  const bool clean =
      runner_->shutdown(std::chrono::milliseconds(int64_t(config_.shutdown_grace_s * 1000)));
  if (http_) http_->stop();
  if (http_thread_.joinable()) http_thread_.join();
  // After the jobs: the "completed" calls of jobs that ended in the grace period go out too.
  if (deliverer_) deliverer_->stop();
  spdlog::info("stopped");
  return clean;
}

}  // namespace p3d::server
