// `portrait3d serve`: the HTTP service (server/) running the pipeline's job function, on
// embedded defaults: 127.0.0.1:8080, job store and files under ./data. `portrait3d worker`: the
// same job function as workers of a shared store, without the API.

#include <pthread.h>
#include <signal.h>

#include <cstdlib>
#include <cstring>
#include <iostream>

#include <spdlog/spdlog.h>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/core/assets.h"
#include "pipeline/core/process_setup.h"
#include "pipeline/job.h"
#include "server/json_log.h"
#include "server/server.h"

namespace p3d::cli {
namespace {

void print_settings(bool worker) {
  const server::ServerConfig defaults;
  std::cout << (worker ? "Runs jobs of a shared store (--store postgresql://...) with no API; "
                         "/healthz,\n/readyz and /metrics answer on the health address."
                       : "Serves the portrait3d HTTP API (see openapi.yaml).")
            << " Every flag can also be set\nthrough its environment variable; the flag wins.\n\n";
  for (const server::Setting& s : server::server_settings()) {
    if (!server::setting_applies(s, worker)) continue;
    const std::string flag = "  --" + s.flag + " " + s.value;
    std::cout << flag << std::string(flag.size() < 32 ? 32 - flag.size() : 1, ' ') << s.help << " ["
              << s.show(defaults) << "]\n"
              << std::string(32, ' ') << "env " << s.env << "\n";
  }
}

int run_service(Args& args, server::Role role) {
  const bool worker = role == server::Role::kWorker;
  std::set<std::string> flags;
  for (const server::Setting& s : server::server_settings()) {
    if (server::setting_applies(s, worker)) flags.insert(s.flag);
  }
  args.parse(flags, {});
  if (args.help()) {
    print_settings(worker);
    return 0;
  }
  args.expect_positionals(0, 0, "no arguments");
  server::ServerConfig config =
      server::load_config([&](const std::string& f) { return args.value(f); }, worker);
  config.size_for_machine(core::available_cores());
  server::use_json_logs();
  // Libraries' own stderr text (libpng's warnings...) joins the JSON log instead of breaking it.
  server::StderrToLog stderr_to_log;

  // SIGTERM and SIGINT are taken by sigwait below: block them before any thread exists, so
  // every thread inherits the mask and none dies of them.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  // An API replica runs no job: it needs neither the models nor their memory.
  if (config.workers != 0) {
    spdlog::info("loading models");
    pipeline::warm_up();
  }
  const bool runs_jobs = config.workers > 0;
  server::Server service(
      config, pipeline::run_job,
      [runs_jobs] {
        if (runs_jobs) core::verify_all_assets();
      },
      role);
  service.start();

  int signal_number = 0;
  sigwait(&signals, &signal_number);
  spdlog::info("received {}", strsignal(signal_number));
  if (!service.shutdown()) {
    // A job ignored its cancel flag; its state is in the store and the next start recovers it.
    spdlog::warn("a job did not stop; exiting without waiting for it");
    stderr_to_log.stop();
    std::_Exit(0);
  }
  return 0;
}

int run_serve(Args& args) {
  return run_service(args, server::Role::kApi);
}

int run_worker(Args& args) {
  return run_service(args, server::Role::kWorker);
}

P3D_COMMAND("serve", "serve [--host ADDR] [--port N] [--data-dir DIR] ... (--help lists all)",
            "run the HTTP service (default http://127.0.0.1:8080, data in ./data)", run_serve);
P3D_COMMAND("worker", "worker --store postgresql://... [--workers N] ... (--help lists all)",
            "run jobs of a shared store, no API (health on http://127.0.0.1:8081)", run_worker);

}  // namespace
}  // namespace p3d::cli
