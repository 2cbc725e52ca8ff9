#include "server/json_log.h"

#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstdio>
#include <mutex>
#include <regex>
#include <system_error>

#include <spdlog/pattern_formatter.h>
#include <spdlog/sinks/base_sink.h>

#include "proto/job_resource.h"

namespace p3d::server {
namespace {

thread_local std::string current_job;
thread_local const nlohmann::json* current_fields = nullptr;

class JsonFormatter : public spdlog::formatter {
 public:
  void format(const spdlog::details::log_msg& msg, spdlog::memory_buf_t& dest) override {
    const auto ms =
        std::chrono::duration_cast<std::chrono::milliseconds>(msg.time.time_since_epoch()).count();
    nlohmann::json line = {{"time", rfc3339_utc(ms)},
                           {"level", spdlog::level::to_string_view(msg.level).data()},
                           {"msg", std::string(msg.payload.data(), msg.payload.size())}};
    if (!current_job.empty()) line["job_id"] = current_job;
    if (current_fields) {
      for (const auto& item : current_fields->items()) line[item.key()] = item.value();
    }
    // Replace invalid UTF-8 from a message rather than throwing inside the logger.
    const std::string text =
        line.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
    dest.append(text.data(), text.data() + text.size());
  }
  std::unique_ptr<spdlog::formatter> clone() const override {
    return std::make_unique<JsonFormatter>();
  }
};

// Writes each formatted line with write(2) to a file descriptor it owns: unbuffered, so a line is
// out as soon as it is logged.
class FdSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  explicit FdSink(int fd) : fd_(fd) {}
  ~FdSink() override { close(fd_); }

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    spdlog::memory_buf_t line;
    formatter_->format(msg, line);
    const char* data = line.data();
    size_t left = line.size();
    while (left > 0) {
      const ssize_t n = write(fd_, data, left);
      if (n < 0 && errno == EINTR) continue;
      if (n <= 0) return;  // nowhere left to report it
      data += n;
      left -= size_t(n);
    }
  }
  void flush_() override {}

 private:
  int fd_;
};

int checked(int result, const char* what) {
  if (result < 0) throw std::system_error(errno, std::generic_category(), what);
  return result;
}

void log_stderr_line(std::string line) {
  while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
  if (line.find_first_not_of(" \t") == std::string::npos) return;
  nlohmann::json fields = {{"stream", "stderr"}};
  const std::string library = stderr_line_library(line);
  if (!library.empty()) fields["library"] = library;
  log_fields(spdlog::level::warn, line, fields);
}

}  // namespace

void use_json_logs() {
  spdlog::set_formatter(std::make_unique<JsonFormatter>());
}

LogJobScope::LogJobScope(const std::string& job_id) : previous_(current_job) {
  current_job = job_id;
}
LogJobScope::~LogJobScope() {
  current_job = previous_;
}

void log_fields(spdlog::level::level_enum level, const std::string& message,
                const nlohmann::json& fields) {
  current_fields = &fields;
  spdlog::log(level, "{}", message);
  current_fields = nullptr;
}

std::string stderr_line_library(const std::string& line) {
  static const std::regex named(
      R"(^(lib[A-Za-z0-9_.+-]*|[A-Za-z][A-Za-z0-9_.+-]*(?= (warning|error):)))"
      R"((:| warning:| error:))");
  std::smatch m;
  return std::regex_search(line, m, named) ? m[1].str() : std::string();
}

StderrToLog::StderrToLog() {
  std::fflush(stderr);
  saved_stderr_ = checked(fcntl(STDERR_FILENO, F_DUPFD_CLOEXEC, 3), "dup stderr");
  auto sink = std::make_shared<FdSink>(checked(fcntl(STDERR_FILENO, F_DUPFD_CLOEXEC, 3), "dup"));
  sink->set_formatter(std::make_unique<JsonFormatter>());
  spdlog::default_logger()->sinks() = {sink};
  int ends[2];
  checked(pipe2(ends, O_CLOEXEC), "pipe");
  read_end_ = ends[0];
  checked(dup2(ends[1], STDERR_FILENO), "dup2");  // fd 2 itself stays open across exec
  close(ends[1]);
  reader_ = std::thread([this] { pump(); });
}

StderrToLog::~StderrToLog() {
  stop();
}

void StderrToLog::stop() {
  if (!reader_.joinable()) return;
  std::fflush(stderr);
  // The pipe's last write end was fd 2 (serve starts no child that could hold a copy): the
  // reader drains it and reads end of file.
  dup2(saved_stderr_, STDERR_FILENO);
  reader_.join();
  close(read_end_);
  close(saved_stderr_);
}

void StderrToLog::pump() {
  std::string pending;
  char buffer[4096];
  for (;;) {
    // A line without its newline yet is logged after 200 ms, so nothing waits for the next one.
    pollfd p = {read_end_, POLLIN, 0};
    const int ready = poll(&p, 1, pending.empty() ? -1 : 200);
    if (ready < 0 && errno == EINTR) continue;
    if (ready == 0) {
      log_stderr_line(std::move(pending));
      pending.clear();
      continue;
    }
    const ssize_t n = read(read_end_, buffer, sizeof(buffer));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) break;
    pending.append(buffer, size_t(n));
    size_t start = 0;
    for (size_t end; (end = pending.find('\n', start)) != std::string::npos; start = end + 1) {
      log_stderr_line(pending.substr(start, end - start));
    }
    pending.erase(0, start);
    if (pending.size() > 16384) {
      log_stderr_line(std::move(pending));
      pending.clear();
    }
  }
  log_stderr_line(std::move(pending));
}

}  // namespace p3d::server
