// `portrait3d serve`: the HTTP service (server/) running the pipeline's job function, on
// embedded defaults: 127.0.0.1:8080, job store and files under ./data.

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

void print_settings() {
  const server::ServerConfig defaults;
  std::cout << "Serves the portrait3d HTTP API (see openapi.yaml). Every flag can also be set\n"
               "through its environment variable; the flag wins.\n\n";
  for (const server::Setting& s : server::server_settings()) {
    const std::string flag = "  --" + s.flag + " " + s.value;
    std::cout << flag << std::string(flag.size() < 32 ? 32 - flag.size() : 1, ' ') << s.help << " ["
              << s.show(defaults) << "]\n"
              << std::string(32, ' ') << "env " << s.env << "\n";
  }
}

int run_serve(Args& args) {
  std::set<std::string> flags;
  for (const server::Setting& s : server::server_settings()) flags.insert(s.flag);
  args.parse(flags, {});
  if (args.help()) {
    print_settings();
    return 0;
  }
  args.expect_positionals(0, 0, "no arguments");
  server::ServerConfig config =
      server::load_config([&](const std::string& f) { return args.value(f); });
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

  spdlog::info("loading models");
  pipeline::warm_up();
  server::Server service(config, pipeline::run_job, [] { core::verify_all_assets(); });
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

P3D_COMMAND("serve", "serve [--host ADDR] [--port N] [--data-dir DIR] ... (--help lists all)",
            "run the HTTP service (default http://127.0.0.1:8080, data in ./data)", run_serve);

}  // namespace
}  // namespace p3d::cli
