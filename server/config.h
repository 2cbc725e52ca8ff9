#pragma once
// Settings of `portrait3d serve`. Every setting has a flag and an environment variable; the flag
// wins. The table below is the one place that names them, so --help and the docs agree.

#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "proto/job.h"

namespace p3d::core {
struct ImageLimits;
}

namespace p3d::server {

struct ServerConfig {
  std::string host = "127.0.0.1";
  int port = 8080;  // 0 = any free port
  std::filesystem::path data_dir = "data";
  std::string store = "sqlite";  // or a postgresql:// URL (server/store/job_store.h)
  int workers = -1;              // jobs at a time; -1 = sized for the machine, 0 = none (API only)
  int worker_threads = 0;        // torch threads per worker; 0 = cores / workers
  int queue_size = 16;           // queued jobs beyond which POST answers 429
  int max_attempts = 2;          // a job interrupted by a crash is run again until this many tries
  int http_threads = 16;
  int max_event_streams = 8;            // concurrent SSE streams (each holds an HTTP thread)
  int64_t max_upload_bytes = 16 << 20;  // per image
  int64_t max_pixels = 40000000;        // per image, read from the header before decoding
  int min_image_side = 32;
  // A driving video (reenactment): checked at upload, and the limits its job decodes under.
  VideoLimits video;
  double retention_s = 7 * 86400.0;       // finished jobs and their files expire after this
  double shutdown_grace_s = 30;           // SIGTERM: running jobs get this long to finish
  double request_timeout_s = 30;          // socket read/write timeout of one request
  double lease_s = 15;                    // a worker silent this long loses its job (shared store)
  std::string health_host = "127.0.0.1";  // `worker`: its /healthz, /readyz and /metrics
  int health_port = 8081;
  std::vector<std::string> api_keys;      // empty = no authentication
  std::vector<std::string> cors_origins;  // "*" allows any origin
  std::filesystem::path web_dir;          // the web app's files; "" = the installed web/
  // Standard Webhooks secrets ("whsec_..."); every one signs each call (rotation). None = jobs
  // may not ask for a webhook.
  std::vector<std::string> webhook_secrets;
  std::vector<std::string> webhook_allow_hosts;  // webhook hosts exempt from the address check

  // Resolves the "sized for the machine" defaults for a machine with `cores` cores.
  void size_for_machine(int cores);
};

// The limits every uploaded image is checked against (pipeline/core/image_io.h).
core::ImageLimits upload_image_limits(const ServerConfig& config);
// The largest request body: two images, a driving video and the small parts, each at its own
// limit. Only the part checks give a specific 413; this one keeps a body from growing unbounded.
int64_t max_request_bytes(const ServerConfig& config);

// Which commands take a setting.
enum class SettingScope { kServe, kWorker, kBoth };

struct Setting {
  std::string flag;   // without "--"
  std::string env;    // PORTRAIT3D_...
  std::string value;  // metavariable for --help
  std::string help;
  std::function<void(ServerConfig&, const std::string&)> apply;  // throws p3d::Error
  std::function<std::string(const ServerConfig&)> show;          // the default, for --help
  SettingScope scope = SettingScope::kServe;
};

const std::vector<Setting>& server_settings();
bool setting_applies(const Setting& setting, bool worker_command);

// Applies each setting of the command from `flag_value(flag)` if set, else from the environment.
// Throws p3d::Error(kInvalidArgument) naming the flag or variable.
ServerConfig load_config(
    const std::function<std::optional<std::string>(const std::string&)>& flag_value,
    bool worker_command = false);

// "90", "90s", "15m", "2h", "7d" -> seconds.
double parse_duration(const std::string& text, const std::string& name);

}  // namespace p3d::server
