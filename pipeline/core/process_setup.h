#pragma once
// Process-wide settings every binary applies first: torch threads, oneDNN, malloc, logging.

#include <string>

namespace p3d::core {

struct ProcessOptions {
  int threads = 0;                 // torch intra-op threads; 0 = all cores of the machine
  std::string log_level = "info";  // spdlog level name: trace, debug, info, warn, error, off
};

// Call once at start-up, before any tensor work. Throws p3d::Error(kInvalidArgument) for an
// unknown log level.
void setup_process(const ProcessOptions& options);

// Throws p3d::Error(kInvalidArgument) unless `name` is one of the log levels above.
void check_log_level(const std::string& name);

// Torch threads for the calling thread's work (each worker of a pool can take its share).
void set_compute_threads(int threads);

// Cores this process may use (sched affinity), at least 1.
int available_cores();

}  // namespace p3d::core
