#pragma once
// Test support: the real build/portrait3d (`serve`, `worker`) as a child process whose JSON log
// goes to a file, and reading that log back. The process dies with its ServiceProcess object
// (SIGKILL when it still runs), and with the test process too (PR_SET_PDEATHSIG), so a failed
// assertion or a test killed by ctest's timeout leaves no server behind.

#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

namespace p3d::testing {

inline const std::filesystem::path& portrait3d_exe() {
  static const std::filesystem::path exe = std::filesystem::path(P3D_BINARY_DIR) / "portrait3d";
  return exe;
}

inline std::string read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The lines of a JSON log, parsed; every line must be a JSON object (a failure otherwise). A
// last line without its newline is left out: the process may be writing it right now.
inline std::vector<nlohmann::json> json_log_lines(const std::string& log) {
  std::vector<nlohmann::json> lines;
  for (size_t at = 0, end; (end = log.find('\n', at)) != std::string::npos; at = end + 1) {
    const std::string line = log.substr(at, end - at);
    lines.push_back(nlohmann::json::parse(line, nullptr, false));
    EXPECT_TRUE(lines.back().is_object()) << line;
  }
  return lines;
}

// How `status` (a wait status) reads: "exit 0", "signal 9".
inline std::string describe_wait_status(int status) {
  if (WIFEXITED(status)) return "exit " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "signal " + std::to_string(WTERMSIG(status));
  return "status " + std::to_string(status);
}

class ServiceProcess {
 public:
  // Starts `portrait3d ARGS...` with stdout and stderr appended to `log_file`.
  ServiceProcess(const std::vector<std::string>& args, std::filesystem::path log_file)
      : log_file_(std::move(log_file)) {
    log_offset_ = std::filesystem::exists(log_file_) ? std::filesystem::file_size(log_file_) : 0;
    // Everything the child needs is made before fork: it only calls async-signal-safe functions.
    std::vector<std::string> argv_strings{portrait3d_exe().string()};
    argv_strings.insert(argv_strings.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : argv_strings) argv.push_back(a.data());
    argv.push_back(nullptr);
    const pid_t parent = getpid();
    pid_ = fork();
    if (pid_ == 0) {
      prctl(PR_SET_PDEATHSIG, SIGKILL);
      if (getppid() != parent) _exit(126);  // the test process is gone already
      const int fd = open(log_file_.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
      if (fd < 0) _exit(125);
      dup2(fd, 1);
      dup2(fd, 2);
      execv(argv[0], argv.data());
      const char failed[] = "{\"level\":\"error\",\"msg\":\"test: cannot execute portrait3d\"}\n";
      (void)!write(2, failed, sizeof(failed) - 1);
      _exit(127);
    }
  }
  ~ServiceProcess() { kill9(); }
  ServiceProcess(const ServiceProcess&) = delete;
  ServiceProcess& operator=(const ServiceProcess&) = delete;

  pid_t pid() const { return pid_; }
  int port() const { return port_; }
  bool alive() const { return pid_ > 0 && exit_status_ == std::nullopt; }
  std::optional<int> exit_status() const { return exit_status_; }  // a wait status, once ended
  const std::filesystem::path& log_file() const { return log_file_; }
  // What this process has written to its log file so far.
  std::string log() const { return read_file(log_file_).substr(log_offset_); }

  // Waits until the log says "listening on http://127.0.0.1:PORT" (the API's address or a
  // worker's health address); returns the port, 0 when the process exited or time ran out.
  int wait_listening(std::chrono::milliseconds timeout = std::chrono::seconds(60)) {
    static const std::regex listening(R"(listening on http://127\.0\.0\.1:([0-9]+))");
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (port_ == 0 && alive() && std::chrono::steady_clock::now() < deadline) {
      std::smatch m;
      const std::string text = log();
      if (std::regex_search(text, m, listening)) {
        port_ = std::stoi(m[1]);
      } else {
        reap();
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
    }
    return port_;
  }

  void signal(int signal_number) {
    if (alive()) ::kill(pid_, signal_number);
  }

  // Waits for the process to end; its wait status, nullopt when it still runs after `timeout`.
  std::optional<int> wait_exit(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (alive() && std::chrono::steady_clock::now() < deadline) {
      if (!reap()) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return exit_status_;
  }

  // SIGKILL, and reaps it.
  void kill9() {
    if (!alive()) return;
    ::kill(pid_, SIGKILL);
    int status = 0;
    exit_status_ = waitpid(pid_, &status, 0) == pid_ ? status : -1;
  }

 private:
  // True once the process has ended (its wait status is kept).
  bool reap() {
    if (!alive()) return true;
    int status = 0;
    const pid_t got = waitpid(pid_, &status, WNOHANG);
    if (got == pid_) exit_status_ = status;
    if (got < 0) exit_status_ = -1;  // not our child any more: nothing to wait for
    return !alive();
  }

  std::filesystem::path log_file_;
  size_t log_offset_ = 0;
  pid_t pid_ = -1;
  int port_ = 0;
  std::optional<int> exit_status_;
};

}  // namespace p3d::testing
