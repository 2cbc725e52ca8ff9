#include "server/webhooks/webhook_deliverer.h"

#include <httplib.h>

#include <chrono>
#include <cmath>
#include <random>

#include <spdlog/spdlog.h>

#include "proto/error.h"
#include "proto/http_url.h"
#include "server/json_log.h"
#include "server/webhooks/webhook_destination.h"

namespace p3d::server {
namespace {

// Two at a time: one receiver that hangs until its timeout does not hold up the others.
constexpr int kSenders = 2;
// Longer than one attempt can take (5 s connect + 10 s write + 10 s read), so a live holder
// never loses a delivery to another process mid-attempt.
constexpr int64_t kLeaseMs = 60000;
constexpr size_t kMaxAnswerBytes = 4096;

double unit_random() {
  thread_local std::mt19937_64 rng{std::random_device{}()};
  return std::uniform_real_distribution<double>(0, 1)(rng);
}

}  // namespace

std::optional<int64_t> webhook_retry_delay_ms(int attempts, double jitter) {
  if (attempts >= kWebhookAttempts) return std::nullopt;
  const double base_s = std::min(600.0, std::ldexp(1.0, std::max(0, attempts - 1)));
  return int64_t(base_s * 1000 * (0.8 + 0.4 * jitter));
}

WebhookDeliverer::WebhookDeliverer(JobStore& store, const WebhookSigner& signer,
                                   std::vector<std::string> allow_hosts, std::string holder,
                                   Metrics& metrics)
    : store_(store),
      signer_(signer),
      allow_hosts_(std::move(allow_hosts)),
      holder_(std::move(holder)),
      metrics_(metrics) {}

WebhookDeliverer::~WebhookDeliverer() {
  stop();
}

void WebhookDeliverer::start() {
  for (int i = 0; i < kSenders; ++i) senders_.emplace_back([this] { sender_loop(); });
}

void WebhookDeliverer::stop() {
  stopping_ = true;
  store_.webhooks().bump();
  for (std::thread& t : senders_) t.join();
  senders_.clear();
}

void WebhookDeliverer::sender_loop() {
  while (!stopping_) {
    const uint64_t seen = store_.webhooks().count();
    std::vector<WebhookDelivery> due;
    try {
      due = store_.claim_webhooks(holder_, kLeaseMs, 1);
    } catch (const std::exception& e) {
      spdlog::error("claiming webhook deliveries failed: {}", e.what());
    }
    if (due.empty()) {
      // Woken by a new delivery here or (shared store) anywhere; the timeout finds retries that
      // have come due.
      store_.webhooks().wait(seen, std::chrono::seconds(1), [this] { return bool(stopping_); });
      continue;
    }
    for (const WebhookDelivery& delivery : due) {
      const WebhookAttempt result = attempt(delivery);
      try {
        store_.settle_webhook(delivery.id, holder_, result);
      } catch (const std::exception& e) {
        // The lease lapses and the delivery is attempted again: at least once.
        spdlog::error("recording webhook delivery {} failed: {}", delivery.id, e.what());
      }
    }
  }
}

WebhookAttempt WebhookDeliverer::attempt(const WebhookDelivery& d) {
  using Outcome = WebhookAttempt::Outcome;
  LogJobScope scope(d.job_id);
  WebhookAttempt result;
  int status = 0;
  try {
    const HttpUrl url = parse_http_url(d.url, "webhook");
    const std::string address = webhook_address(url, allow_hosts_, "webhook");
    const bool v6 = url.host.find(':') != std::string::npos;
    httplib::Client client(url.scheme + "://" + (v6 ? "[" + url.host + "]" : url.host) + ":" +
                           std::to_string(url.port));
    // Connect to the address that was checked, not to what a second lookup might answer.
    if (!address.empty()) client.set_hostname_addr_map({{url.host, address}});
    client.set_connection_timeout(5);
    client.set_read_timeout(10);
    client.set_write_timeout(10);
    client.set_follow_location(false);
    client.set_keep_alive(false);
    const int64_t timestamp = unix_ms_now() / 1000;
    httplib::Request req;
    req.method = "POST";
    req.path = url.target;
    req.headers = {{"Content-Type", "application/json"},
                   {"User-Agent", "portrait3d-webhooks"},
                   {"webhook-id", d.id},
                   {"webhook-timestamp", std::to_string(timestamp)},
                   {"webhook-signature", signer_.signature(d.id, timestamp, d.body)}};
    req.body = d.body;
    std::string answer;
    req.content_receiver = [&answer](const char* data, size_t size, uint64_t, uint64_t) {
      answer.append(data, std::min(size, kMaxAnswerBytes - answer.size()));
      return answer.size() < kMaxAnswerBytes;  // the rest is never read
    };
    httplib::Response res;
    httplib::Error error = httplib::Error::Success;
    // Canceled: the answer was longer than we read, its status is known.
    if (!client.send(req, res, error) && !(error == httplib::Error::Canceled && res.status > 0)) {
      result = {Outcome::kRetry, 0, "no answer: " + httplib::to_string(error)};
    } else if (res.status >= 200 && res.status < 300) {
      status = res.status;
    } else {
      status = res.status;
      result = {Outcome::kRetry, 0, "HTTP " + std::to_string(res.status)};
    }
  } catch (const Error& e) {
    // A host that now resolves to an internal address is refused for good; one that does not
    // resolve may again.
    const bool refused = e.code() == ErrorCode::kInvalidArgument;
    result = {refused ? Outcome::kFailed : Outcome::kRetry, 0, e.what()};
  }
  const double ms = double(unix_ms_now() - d.created_ms);
  if (result.outcome == Outcome::kDelivered) {
    metrics_.count_webhook("delivered");
    log_fields(
        spdlog::level::info, "webhook delivered",
        {{"event", d.event}, {"attempt", d.attempts}, {"status", status}, {"ms_since_event", ms}});
    return result;
  }
  const std::optional<int64_t> delay = result.outcome == Outcome::kRetry
                                           ? webhook_retry_delay_ms(d.attempts, unit_random())
                                           : std::nullopt;
  if (delay) {
    result.retry_in_ms = *delay;
    metrics_.count_webhook("retried");
    log_fields(spdlog::level::warn, "webhook attempt failed; will retry",
               {{"event", d.event},
                {"attempt", d.attempts},
                {"error", result.error},
                {"retry_in_s", double(*delay) / 1000}});
  } else {
    result.outcome = Outcome::kFailed;
    metrics_.count_webhook("failed");
    log_fields(spdlog::level::err, "webhook given up",
               {{"event", d.event}, {"attempt", d.attempts}, {"error", result.error}});
  }
  return result;
}

}  // namespace p3d::server
