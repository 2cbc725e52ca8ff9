#include "server/config.h"

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "pipeline/core/image_io.h"
#include "proto/error.h"
#include "server/store/job_store.h"
#include "server/webhooks/webhook_signature.h"

namespace p3d::server {
namespace {

[[noreturn]] void bad(const std::string& name, const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, name + ": " + message);
}

int64_t parse_int(const std::string& text, const std::string& name, int64_t min, int64_t max) {
  size_t used = 0;
  int64_t v = 0;
  try {
    v = std::stoll(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != text.size()) bad(name, "'" + text + "' is not an integer");
  if (v < min || v > max) {
    bad(name, "must be in [" + std::to_string(min) + ", " + std::to_string(max) + "]");
  }
  return v;
}

// "16M", "512k", "1G" or plain bytes.
int64_t parse_bytes(const std::string& text, const std::string& name) {
  int64_t scale = 1;
  std::string digits = text;
  if (!text.empty()) {
    const char unit = char(std::toupper(text.back()));
    if (unit == 'K' || unit == 'M' || unit == 'G') {
      scale = unit == 'K' ? 1 << 10 : unit == 'M' ? 1 << 20 : 1 << 30;
      digits.pop_back();
    }
  }
  return parse_int(digits, name, 1, (int64_t(1) << 40) / scale) * scale;
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    const size_t a = item.find_first_not_of(" \t\r\n");
    const size_t b = item.find_last_not_of(" \t\r\n");
    if (a != std::string::npos) out.push_back(item.substr(a, b - a + 1));
  }
  return out;
}

// One key per line; blank lines and #comments are skipped.
std::vector<std::string> read_keys_file(const std::string& path, const std::string& name) {
  std::ifstream in(path);
  if (!in) bad(name, "cannot read " + path);
  std::vector<std::string> keys;
  std::string line;
  while (std::getline(in, line)) {
    for (const std::string& key : split_list(line)) {
      if (key[0] != '#') keys.push_back(key);
    }
  }
  if (keys.empty()) bad(name, path + " holds no keys");
  return keys;
}

std::string show_duration(double s) {
  std::ostringstream out;
  out << s << "s";
  return out.str();
}

std::string join(const std::vector<std::string>& items) {
  std::string out;
  for (const std::string& item : items) out += (out.empty() ? "" : ",") + item;
  return out.empty() ? "(none)" : out;
}

}  // namespace

void ServerConfig::size_for_machine(int cores) {
  cores = std::max(1, cores);
  // Each job keeps its cores busy; more workers than cores / 2 only slows every job down.
  if (workers < 0) workers = std::max(1, cores / 4);
  if (worker_threads <= 0) worker_threads = std::max(1, cores / std::max(1, workers));
}

double parse_duration(const std::string& text, const std::string& name) {
  double scale = 1;
  std::string digits = text;
  if (!text.empty() && std::isalpha(uint8_t(text.back()))) {
    switch (text.back()) {
      case 's':
        scale = 1;
        break;
      case 'm':
        scale = 60;
        break;
      case 'h':
        scale = 3600;
        break;
      case 'd':
        scale = 86400;
        break;
      default:
        bad(name, "'" + text + "': the unit must be s, m, h or d");
    }
    digits.pop_back();
  }
  size_t used = 0;
  double v = -1;
  try {
    v = std::stod(digits, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used == 0 || used != digits.size() || !(v >= 0) || v > 1e9) {
    bad(name, "'" + text + "' is not a duration such as 30s, 15m, 2h or 7d");
  }
  return v * scale;
}

core::ImageLimits upload_image_limits(const ServerConfig& config) {
  core::ImageLimits limits;
  limits.max_bytes = size_t(config.max_upload_bytes);
  limits.max_pixels = config.max_pixels;
  limits.min_side = config.min_image_side;
  return limits;
}

int64_t max_request_bytes(const ServerConfig& config) {
  return 2 * config.max_upload_bytes + config.video.max_bytes + (1 << 20);
}

const std::vector<Setting>& server_settings() {
  using C = ServerConfig;
  using S = const std::string&;
  auto num = [](auto v) { return std::to_string(v); };
  static const std::vector<Setting> settings = {
      {"host", "PORTRAIT3D_HOST", "ADDR", "address to listen on", [](C& c, S v) { c.host = v; },
       [](const C& c) { return c.host; }},
      {"port", "PORTRAIT3D_PORT", "N", "TCP port (0 = any free port)",
       [](C& c, S v) { c.port = int(parse_int(v, "port", 0, 65535)); },
       [=](const C& c) { return num(c.port); }},
      {"data-dir", "PORTRAIT3D_DATA_DIR", "DIR",
       "embedded store and files (sqlite); a shared store's workers keep scratch copies here",
       [](C& c, S v) { c.data_dir = v; }, [](const C& c) { return c.data_dir.string(); },
       SettingScope::kBoth},
      {"store", "PORTRAIT3D_STORE", "URL",
       "sqlite (embedded, in the data dir) or postgresql://USER:PASSWORD@HOST:PORT/DB (shared)",
       [](C& c, S v) {
         if (v != "sqlite" && !is_shared_store(v)) {
           bad("store", "expected sqlite or a postgresql:// URL");
         }
         c.store = v;
       },
       [](const C& c) { return c.store; }, SettingScope::kBoth},
      {"workers", "PORTRAIT3D_WORKERS", "N",
       "jobs run at once (auto = cores / 4, at least 1; 0 = none: an API replica)",
       [](C& c, S v) { c.workers = v == "auto" ? -1 : int(parse_int(v, "workers", 0, 256)); },
       [=](const C& c) { return c.workers < 0 ? std::string("auto") : num(c.workers); },
       SettingScope::kBoth},
      {"worker-threads", "PORTRAIT3D_WORKER_THREADS", "N",
       "compute threads per worker (0 = cores / workers)",
       [](C& c, S v) { c.worker_threads = int(parse_int(v, "worker-threads", 0, 256)); },
       [=](const C& c) { return num(c.worker_threads); }, SettingScope::kBoth},
      {"queue-size", "PORTRAIT3D_QUEUE_SIZE", "N", "queued jobs before POST answers 429",
       [](C& c, S v) { c.queue_size = int(parse_int(v, "queue-size", 1, 100000)); },
       [=](const C& c) { return num(c.queue_size); }},
      {"max-attempts", "PORTRAIT3D_MAX_ATTEMPTS", "N",
       "runs of a job interrupted by a crash before it fails with code interrupted",
       [](C& c, S v) { c.max_attempts = int(parse_int(v, "max-attempts", 1, 10)); },
       [=](const C& c) { return num(c.max_attempts); }, SettingScope::kBoth},
      {"http-threads", "PORTRAIT3D_HTTP_THREADS", "N", "threads answering HTTP requests",
       [](C& c, S v) { c.http_threads = int(parse_int(v, "http-threads", 2, 1024)); },
       [=](const C& c) { return num(c.http_threads); }},
      {"max-event-streams", "PORTRAIT3D_MAX_EVENT_STREAMS", "N",
       "concurrent event streams (each holds an HTTP thread)",
       [](C& c, S v) { c.max_event_streams = int(parse_int(v, "max-event-streams", 1, 1024)); },
       [=](const C& c) { return num(c.max_event_streams); }},
      {"max-upload-bytes", "PORTRAIT3D_MAX_UPLOAD_BYTES", "BYTES",
       "largest image upload, e.g. 16M (larger: 413); a request body may hold two images and "
       "a driving video",
       [](C& c, S v) { c.max_upload_bytes = parse_bytes(v, "max-upload-bytes"); },
       [=](const C& c) { return num(c.max_upload_bytes); }},
      {"max-pixels", "PORTRAIT3D_MAX_PIXELS", "N", "largest width * height of an image",
       [](C& c, S v) { c.max_pixels = parse_int(v, "max-pixels", 1024, int64_t(1) << 32); },
       [=](const C& c) { return num(c.max_pixels); }},
      {"min-image-side", "PORTRAIT3D_MIN_IMAGE_SIDE", "N", "smallest image width or height",
       [](C& c, S v) { c.min_image_side = int(parse_int(v, "min-image-side", 1, 4096)); },
       [=](const C& c) { return num(c.min_image_side); }},
      // Both commands: the API checks an upload against them, a worker decodes under them.
      {"max-video-bytes", "PORTRAIT3D_MAX_VIDEO_BYTES", "BYTES",
       "largest driving video upload, e.g. 64M (larger: 413 video_too_large)",
       [](C& c, S v) { c.video.max_bytes = parse_bytes(v, "max-video-bytes"); },
       [=](const C& c) { return num(c.video.max_bytes); }, SettingScope::kBoth},
      {"max-video-seconds", "PORTRAIT3D_MAX_VIDEO_SECONDS", "DURATION",
       "longest driving video, e.g. 30s",
       [](C& c, S v) {
         c.video.max_seconds = parse_duration(v, "max-video-seconds");
         if (c.video.max_seconds <= 0) bad("max-video-seconds", "must be over 0");
       },
       [](const C& c) { return show_duration(c.video.max_seconds); }, SettingScope::kBoth},
      {"max-video-frames", "PORTRAIT3D_MAX_VIDEO_FRAMES", "N", "most frames of a driving video",
       [](C& c, S v) { c.video.max_frames = int(parse_int(v, "max-video-frames", 1, 100000)); },
       [=](const C& c) { return num(c.video.max_frames); }, SettingScope::kBoth},
      {"max-video-pixels", "PORTRAIT3D_MAX_VIDEO_PIXELS", "N",
       "largest width * height of a driving video's frames",
       [](C& c, S v) {
         c.video.max_pixels = parse_int(v, "max-video-pixels", 1024, int64_t(1) << 28);
       },
       [=](const C& c) { return num(c.video.max_pixels); }, SettingScope::kBoth},
      {"retention", "PORTRAIT3D_RETENTION", "DURATION",
       "finished jobs and their files are deleted after this, e.g. 7d",
       [](C& c, S v) { c.retention_s = parse_duration(v, "retention"); },
       [](const C& c) { return show_duration(c.retention_s); }, SettingScope::kBoth},
      {"shutdown-grace", "PORTRAIT3D_SHUTDOWN_GRACE", "DURATION",
       "on SIGTERM, running jobs get this long before they are requeued",
       [](C& c, S v) { c.shutdown_grace_s = parse_duration(v, "shutdown-grace"); },
       [](const C& c) { return show_duration(c.shutdown_grace_s); }, SettingScope::kBoth},
      {"lease", "PORTRAIT3D_LEASE", "DURATION",
       "shared store: a job whose worker has not renewed it for this long runs elsewhere",
       [](C& c, S v) { c.lease_s = std::max(1.0, parse_duration(v, "lease")); },
       [](const C& c) { return show_duration(c.lease_s); }, SettingScope::kBoth},
      {"health-host", "PORTRAIT3D_HEALTH_HOST", "ADDR",
       "address of the worker's /healthz, /readyz and /metrics",
       [](C& c, S v) { c.health_host = v; }, [](const C& c) { return c.health_host; },
       SettingScope::kWorker},
      {"health-port", "PORTRAIT3D_HEALTH_PORT", "N", "port of the worker's health endpoints",
       [](C& c, S v) { c.health_port = int(parse_int(v, "health-port", 0, 65535)); },
       [=](const C& c) { return num(c.health_port); }, SettingScope::kWorker},
      {"request-timeout", "PORTRAIT3D_REQUEST_TIMEOUT", "DURATION",
       "read/write timeout of a request",
       [](C& c, S v) { c.request_timeout_s = std::max(1.0, parse_duration(v, "request-timeout")); },
       [](const C& c) { return show_duration(c.request_timeout_s); }},
      {"api-keys", "PORTRAIT3D_API_KEYS", "KEY,...",
       "required Bearer keys (none = no authentication)",
       [](C& c, S v) { c.api_keys = split_list(v); },
       [](const C&) { return std::string("(none)"); }},
      {"api-keys-file", "PORTRAIT3D_API_KEYS_FILE", "FILE", "file with one API key per line",
       [](C& c, S v) {
         for (const std::string& key : read_keys_file(v, "api-keys-file"))
           c.api_keys.push_back(key);
       },
       [](const C&) { return std::string("(none)"); }},
      {"cors-origins", "PORTRAIT3D_CORS_ORIGINS", "ORIGIN,...",
       "browser origins allowed to call the API (* = any)",
       [](C& c, S v) { c.cors_origins = split_list(v); },
       [](const C& c) { return join(c.cors_origins); }},
      {"webhook-secret", "PORTRAIT3D_WEBHOOK_SECRET", "SECRET,...",
       "Standard Webhooks secrets (whsec_ + base64) that sign webhook calls; several = "
       "rotation, each signs (none: jobs may not ask for a webhook)",
       [](C& c, S v) {
         c.webhook_secrets = split_list(v);
         for (const std::string& secret : c.webhook_secrets) {
           decode_webhook_secret(secret, "webhook-secret");
         }
       },
       [](const C&) { return std::string("(none)"); }, SettingScope::kBoth},
      {"webhook-allow-hosts", "PORTRAIT3D_WEBHOOK_ALLOW_HOSTS", "HOST,...",
       "webhook hosts called although they are loopback, private or link-local addresses",
       [](C& c, S v) { c.webhook_allow_hosts = split_list(v); },
       [](const C& c) { return join(c.webhook_allow_hosts); }, SettingScope::kBoth},
      {"web-dir", "PORTRAIT3D_WEB_DIR", "DIR",
       "the web app served at / (default: web/ beside the executable)",
       [](C& c, S v) { c.web_dir = v; },
       [](const C& c) {
         return c.web_dir.empty() ? std::string("(installed)") : c.web_dir.string();
       }},
  };
  return settings;
}

bool setting_applies(const Setting& setting, bool worker_command) {
  return setting.scope == SettingScope::kBoth ||
         setting.scope == (worker_command ? SettingScope::kWorker : SettingScope::kServe);
}

ServerConfig load_config(
    const std::function<std::optional<std::string>(const std::string&)>& flag_value,
    bool worker_command) {
  ServerConfig config;
  for (const Setting& s : server_settings()) {
    if (!setting_applies(s, worker_command)) continue;
    std::optional<std::string> v = flag_value(s.flag);
    std::string name = "--" + s.flag;
    if (!v) {
      if (const char* env = std::getenv(s.env.c_str())) v = env, name = s.env;
    }
    if (!v) continue;
    try {
      s.apply(config, *v);
    } catch (const Error& e) {
      // The message names the setting; say which spelling of it was used.
      throw Error(e.code(), name + " (" + e.what() + ")");
    }
  }
  return config;
}

}  // namespace p3d::server
