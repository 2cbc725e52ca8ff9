#pragma once
// Structured logs: one JSON object per line on stderr, with the id of the job the logging
// thread works on, so every line a job causes (the pipeline's too) can be found by its id.

#include <string>
#include <thread>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

namespace p3d::server {

// Replaces the default logger's format with JSON lines.
void use_json_logs();

// While alive, lines logged by this thread carry "job_id".
class LogJobScope {
 public:
  explicit LogJobScope(const std::string& job_id);
  ~LogJobScope();
  LogJobScope(const LogJobScope&) = delete;
  LogJobScope& operator=(const LogJobScope&) = delete;

 private:
  std::string previous_;
};

// Logs `message` with extra top-level fields, e.g. {"status": 404}.
void log_fields(spdlog::level::level_enum level, const std::string& message,
                const nlohmann::json& fields);

// While alive, text that libraries write to file descriptor 2 themselves (libpng's "libpng
// warning: ...", torch's, a stray fprintf) reaches the log as JSON lines instead of raw text:
// fd 2 becomes a pipe whose lines a thread logs at level warn with "stream": "stderr" and, when
// the line starts with one ("libpng warning: ..."), "library". The default logger's sinks are
// replaced first by one that writes to a duplicate of the original stderr. Create it once, before
// other threads log; the destructor puts the original stderr back on fd 2 and logs what the pipe
// still holds (the logger keeps its new sink, on the same file).
class StderrToLog {
 public:
  StderrToLog();
  ~StderrToLog();
  StderrToLog(const StderrToLog&) = delete;
  StderrToLog& operator=(const StderrToLog&) = delete;

  // What the destructor does; the first call counts.
  void stop();

 private:
  void pump();

  int saved_stderr_ = -1;
  int read_end_ = -1;
  std::thread reader_;
};

// The "library" of a line of stderr text: "libpng" for "libpng warning: ...", the name before
// " warning:" or " error:", or a leading "lib...:"; empty when there is none.
std::string stderr_line_library(const std::string& line);

}  // namespace p3d::server
