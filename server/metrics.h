#pragma once
// Counters and histograms for GET /metrics, in the Prometheus text format (version 0.0.4).

#include <map>
#include <mutex>
#include <string>
#include <tuple>
#include <vector>

namespace p3d::server {

class Metrics {
 public:
  void count_request(const std::string& route, const std::string& method, int status);
  void observe_stage(const std::string& stage, double seconds);
  // An attempt at a webhook delivery: "delivered", "retried" (failed, due again later) or
  // "failed" (given up).
  void count_webhook(const std::string& outcome);

  // Job gauges are read from the store at scrape time and passed in.
  std::string render(const std::map<std::string, int64_t>& jobs_by_state, int64_t queue_depth,
                     int64_t running) const;

 private:
  struct Histogram {
    std::vector<int64_t> counts;  // one per bucket bound, cumulative when rendered
    int64_t count = 0;
    double sum = 0;
  };
  mutable std::mutex mutex_;
  std::map<std::tuple<std::string, std::string, int>, int64_t> requests_;
  std::map<std::string, Histogram> stages_;
  std::map<std::string, int64_t> webhooks_;
};

// The route template of a request path, e.g. "/v1/jobs/{id}", for metric labels that do not
// grow with every job id.
std::string route_of(const std::string& path);

}  // namespace p3d::server
