#include "pipeline/core/process_setup.h"

#include <malloc.h>
#include <sched.h>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <torch/torch.h>

#include "proto/error.h"

namespace p3d::core {

int available_cores() {
  cpu_set_t set;
  if (sched_getaffinity(0, sizeof(set), &set) == 0) return std::max(1, CPU_COUNT(&set));
  return 1;
}

void set_compute_threads(int threads) {
  torch::set_num_threads(threads > 0 ? threads : available_cores());
}

void setup_process(const ProcessOptions& options) {
  // glibc hands large tensor buffers back to the OS after every free, and page faults are
  // expensive on these VMs: keep freed memory in the process instead.
  mallopt(M_MMAP_MAX, 0);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  // A thread's own arena grows in 64 MiB heaps and unmaps each one as it empties, whatever the
  // trim threshold: a server worker page-faulted its tensors back in every iteration (a default
  // job 30-50 % slower than `stylize`, whose main thread uses the brk arena;
  // server/bench/service_speed.sh). A heap is only unmapped while the space left around it
  // exceeds the top pad, which 128 MiB never does. One arena for all threads did the same for
  // the worker but made the HTTP threads queue on its lock (10 context switches a request, half
  // the requests/s; server/bench/bench_server.sh).
  mallopt(M_TOP_PAD, 128 << 20);
  // libtorch starts with one thread here; oneDNN convolutions are 9-15x faster than without.
  set_compute_threads(options.threads);
  at::globalContext().setUserEnabledMkldnn(true);
  check_log_level(options.log_level);
  const spdlog::level::level_enum level = spdlog::level::from_str(options.log_level);
  // Logs go to stderr: stdout carries command results (JSON) that callers pipe.
  if (!spdlog::get("portrait3d")) spdlog::set_default_logger(spdlog::stderr_color_mt("portrait3d"));
  spdlog::set_level(level);
}

void check_log_level(const std::string& name) {
  if (spdlog::level::from_str(name) == spdlog::level::off && name != "off") {
    throw Error(ErrorCode::kInvalidArgument,
                "unknown log level '" + name + "' (trace, debug, info, warn, error, off)");
  }
}

}  // namespace p3d::core
