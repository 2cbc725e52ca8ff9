// portrait3d: exemplar-based 3D portrait stylization. One executable, several subcommands.

#include <cstdlib>
#include <iostream>
#include <set>
#include <utility>

#include <spdlog/spdlog.h>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/core/process_setup.h"
#include "proto/error.h"

namespace p3d::cli {

std::vector<Command>& command_registry() {
  static std::vector<Command> commands;
  return commands;
}

namespace {

void print_usage() {
  std::cout
      << "usage: portrait3d [--threads N] [--log-level LEVEL] COMMAND [ARGS]\n"
         "  (environment: PORTRAIT3D_THREADS, PORTRAIT3D_LOG_LEVEL; the flags win)\n\ncommands:\n";
  for (const Command& command : command_registry()) {
    std::cout << "  " << command.name
              << std::string(18 - std::min<size_t>(17, command.name.size()), ' ') << command.summary
              << "\n";
  }
  std::cout << "\n`portrait3d COMMAND --help` shows a command's flags.\n";
}

// One global flag into `options`, from the command line or its environment variable.
void apply_global(const std::string& flag, const std::string& value,
                  core::ProcessOptions& options) {
  Args global({flag, value});
  global.parse({"threads", "log-level"}, {});
  options.threads = global.int_or("threads", options.threads, 0, 256);
  options.log_level = global.value_or("log-level", options.log_level);
}

int run(int argc, char** argv) {
  core::ProcessOptions options;
  std::set<std::string> given;
  int i = 1;
  for (; i < argc; ++i) {
    const std::string arg = argv[i];
    if ((arg == "--threads" || arg == "--log-level") && i + 1 < argc) {
      apply_global(arg, argv[++i], options);
      given.insert(arg);
    } else {
      break;
    }
  }
  // Like every setting of the service, each global flag has an environment variable; a flag on
  // the command line wins.
  for (const auto& [flag, env] :
       {std::pair{"--threads", "PORTRAIT3D_THREADS"}, {"--log-level", "PORTRAIT3D_LOG_LEVEL"}}) {
    const char* value = std::getenv(env);
    if (!value || !*value || given.count(flag)) continue;
    try {
      apply_global(flag, value, options);
      if (std::string(flag) == "--log-level") core::check_log_level(options.log_level);
    } catch (const Error& e) {
      throw Error(e.code(), std::string(env) + ": " + e.what());
    }
  }
  if (i >= argc || std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
    print_usage();
    return i >= argc ? 2 : 0;
  }
  const std::string name = argv[i];
  for (const Command& command : command_registry()) {
    if (command.name != name) continue;
    Args args(std::vector<std::string>(argv + i + 1, argv + argc));
    core::setup_process(options);
    const int status = command.run(args);
    if (args.help()) std::cout << "usage: portrait3d " << command.usage << "\n";
    return status;
  }
  std::cerr << "portrait3d: unknown command '" << name << "'\n";
  print_usage();
  return 2;
}

}  // namespace
}  // namespace p3d::cli

int main(int argc, char** argv) {
  // Bad input ends in one line on stderr and a non-zero status, never a stack trace.
  try {
    return p3d::cli::run(argc, argv);
  } catch (const p3d::Error& e) {
    std::cerr << "portrait3d: error [" << p3d::error_code_name(e.code()) << "]: " << e.what()
              << "\n";
    return e.code() == p3d::ErrorCode::kInternal ? 70 : 1;
  } catch (const std::exception& e) {
    std::cerr << "portrait3d: internal error: " << e.what() << "\n";
    return 70;
  }
}
