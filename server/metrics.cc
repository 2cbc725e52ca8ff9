#include "server/metrics.h"

#include <regex>
#include <sstream>

#include "proto/job_resource.h"
#include "server/web_app.h"

namespace p3d::server {
namespace {

// Stage durations range from a fraction of a second (geometry) to many minutes (texture).
const std::vector<double> kBuckets = {0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600, 1800};

}  // namespace

std::string route_of(const std::string& path) {
  static const std::regex job(R"(/v1/jobs/[^/]+)");
  static const std::regex events(R"(/v1/jobs/[^/]+/events)");
  static const std::regex animations(R"(/v1/jobs/[^/]+/animations)");
  static const std::regex artifact(R"(/v1/jobs/[^/]+/artifacts/.+)");
  if (path == "/v1/jobs" || path == "/v1/limits" || path == "/healthz" || path == "/readyz" ||
      path == "/metrics") {
    return path;
  }
  if (std::regex_match(path, job)) return "/v1/jobs/{id}";
  if (std::regex_match(path, events)) return "/v1/jobs/{id}/events";
  if (std::regex_match(path, animations)) return "/v1/jobs/{id}/animations";
  if (std::regex_match(path, artifact)) return "/v1/jobs/{id}/artifacts/{name}";
  if (is_web_path(path)) return "web";
  return "other";
}

void Metrics::count_request(const std::string& route, const std::string& method, int status) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++requests_[{route, method, status}];
}

void Metrics::observe_stage(const std::string& stage, double seconds) {
  std::lock_guard<std::mutex> lock(mutex_);
  Histogram& h = stages_[stage];
  h.counts.resize(kBuckets.size());
  for (size_t i = 0; i < kBuckets.size(); ++i) {
    if (seconds <= kBuckets[i]) ++h.counts[i];
  }
  ++h.count;
  h.sum += seconds;
}

void Metrics::count_webhook(const std::string& outcome) {
  std::lock_guard<std::mutex> lock(mutex_);
  ++webhooks_[outcome];
}

std::string Metrics::render(const std::map<std::string, int64_t>& jobs_by_state,
                            int64_t queue_depth, int64_t running) const {
  std::ostringstream out;
  out << "# HELP portrait3d_jobs Jobs in the store by state.\n# TYPE portrait3d_jobs gauge\n";
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed,
                     JobState::kCanceled}) {
    const auto it = jobs_by_state.find(job_state_name(s));
    out << "portrait3d_jobs{state=\"" << job_state_name(s) << "\"} "
        << (it == jobs_by_state.end() ? 0 : it->second) << "\n";
  }
  out << "# HELP portrait3d_queue_depth Jobs waiting for a worker.\n"
         "# TYPE portrait3d_queue_depth gauge\nportrait3d_queue_depth "
      << queue_depth << "\n";
  out << "# HELP portrait3d_workers_busy Workers running a job.\n"
         "# TYPE portrait3d_workers_busy gauge\nportrait3d_workers_busy "
      << running << "\n";
  std::lock_guard<std::mutex> lock(mutex_);
  out << "# HELP portrait3d_stage_duration_seconds Time per pipeline stage of finished jobs.\n"
         "# TYPE portrait3d_stage_duration_seconds histogram\n";
  for (const auto& [stage, h] : stages_) {
    for (size_t i = 0; i < kBuckets.size(); ++i) {
      out << "portrait3d_stage_duration_seconds_bucket{stage=\"" << stage << "\",le=\""
          << kBuckets[i] << "\"} " << h.counts[i] << "\n";
    }
    out << "portrait3d_stage_duration_seconds_bucket{stage=\"" << stage << "\",le=\"+Inf\"} "
        << h.count << "\n";
    out << "portrait3d_stage_duration_seconds_sum{stage=\"" << stage << "\"} " << h.sum << "\n";
    out << "portrait3d_stage_duration_seconds_count{stage=\"" << stage << "\"} " << h.count << "\n";
  }
  const auto webhooks = [&](const char* name, const char* outcome, const char* help) {
    const auto it = webhooks_.find(outcome);
    out << "# HELP " << name << " " << help << "\n# TYPE " << name << " counter\n"
        << name << " " << (it == webhooks_.end() ? 0 : it->second) << "\n";
  };
  webhooks("portrait3d_webhook_deliveries_total", "delivered",
           "Webhook deliveries this process made (answered 2xx).");
  webhooks("portrait3d_webhook_retries_total", "retried",
           "Webhook attempts of this process that failed and were scheduled again.");
  webhooks("portrait3d_webhook_failures_total", "failed",
           "Webhook deliveries this process gave up (retries spent or host refused).");
  out << "# HELP portrait3d_http_requests_total HTTP requests by route, method and status.\n"
         "# TYPE portrait3d_http_requests_total counter\n";
  for (const auto& [key, n] : requests_) {
    out << "portrait3d_http_requests_total{route=\"" << std::get<0>(key) << "\",method=\""
        << std::get<1>(key) << "\",status=\"" << std::get<2>(key) << "\"} " << n << "\n";
  }
  return out.str();
}

}  // namespace p3d::server
