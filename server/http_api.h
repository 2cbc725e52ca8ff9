#pragma once
// Route handlers of the service (internal to server/). Handlers check the request, call the
// JobRunner and answer with proto/ wire types; p3d::Error thrown anywhere becomes a problem.

#include <atomic>
#include <functional>

#include "server/config.h"
#include "server/job_runner.h"
#include "server/metrics.h"
#include "server/store/job_store.h"

namespace httplib {
class Server;
}

namespace p3d::server {

struct ApiContext {
  const ServerConfig& config;
  JobStore& store;
  JobRunner& runner;
  Metrics& metrics;
  std::function<void()> readiness;
  std::atomic<int> event_streams{0};
  std::atomic<int> waiting_submissions{0};  // POSTs holding their thread for Prefer: wait
};

// kApi: the whole API of openapi.yaml; kHealth: /healthz, /readyz and /metrics only (a worker).
enum class Routes { kApi, kHealth };
void register_routes(httplib::Server& http, ApiContext& context, Routes routes = Routes::kApi);

}  // namespace p3d::server
