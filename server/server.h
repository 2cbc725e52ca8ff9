#pragma once
// The portrait3d service processes: routes, job store, queue and workers under one roof. Jobs
// run only through the JobFn it is given; the server never sees the pipeline's internals.
//   kApi    - `portrait3d serve`: the HTTP API, plus `workers` local workers (0 = an API replica
//             of a shared store);
//   kWorker - `portrait3d worker`: workers of a shared store, with only /healthz, /readyz and
//             /metrics on the health address.

#include <functional>
#include <memory>
#include <thread>

#include "proto/job.h"
#include "server/config.h"

namespace httplib {
class Server;
}

namespace p3d::server {

class JobStore;
class JobRunner;
class Metrics;
class WebhookDeliverer;
class WebhookSigner;
struct ApiContext;

enum class Role { kApi, kWorker };

class Server {
 public:
  // `readiness` throws p3d::Error while the service cannot run jobs (e.g. assets missing).
  Server(ServerConfig config, JobFn job_fn, std::function<void()> readiness,
         Role role = Role::kApi);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Opens the store, recovers earlier jobs, binds and serves on a thread. Throws p3d::Error
  // when the store cannot be opened or the address cannot be bound.
  void start();
  int port() const { return port_; }
  const ServerConfig& config() const { return config_; }

  // Graceful stop: refuses new jobs, gives running ones the grace period, requeues the rest,
  // then closes HTTP. Returns false if a job ignored its cancel flag (the process should exit).
  bool shutdown();

 private:
  ServerConfig config_;
  JobFn job_fn_;
  std::function<void()> readiness_;
  Role role_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<Metrics> metrics_;
  std::unique_ptr<JobRunner> runner_;
  std::unique_ptr<WebhookSigner> signer_;
  std::unique_ptr<WebhookDeliverer> deliverer_;
  std::unique_ptr<ApiContext> context_;
  std::unique_ptr<httplib::Server> http_;
  std::thread http_thread_;
  int port_ = 0;
  bool stopped_ = false;
};

}  // namespace p3d::server
