#pragma once
// Sends the webhook outbox of the job store (JobStore::claim_webhooks): every process of the
// service runs one, so deliveries go out while any process lives, and a delivery claimed by a
// process that died is taken up by another once its lease lapses (at once by the embedded
// store's next process). At least once: a delivery is settled only after its receiver answered
// 2xx, so one cut short between the answer and the record is sent again, with the same
// webhook-id for the receiver to recognise it.
//
// An attempt: the job resource as body, signed (webhook_signature.h), POSTed with a 5 s connect
// and 10 s read/write timeout, no redirect followed and at most 4 KiB of the answer read, to the
// address checked by webhook_destination.h. Anything but 2xx is retried with exponential
// backoff and jitter (webhook_retry_delay_ms) for about an hour, then given up.

#include <atomic>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "server/metrics.h"
#include "server/store/job_store.h"
#include "server/webhooks/webhook_signature.h"

namespace p3d::server {

// Attempts of one delivery before it is given up: the delays between them add up to about
// an hour (webhook_retry_delay_ms).
constexpr int kWebhookAttempts = 15;

// How long to wait after `attempts` failed attempts: 1 s doubling up to 10 min, times a jitter
// factor in [0.8, 1.2) from `jitter` in [0, 1), so the retries of many deliveries that failed
// together spread out; nullopt once kWebhookAttempts are spent (the 14 delays are 57 min).
std::optional<int64_t> webhook_retry_delay_ms(int attempts, double jitter);

class WebhookDeliverer {
 public:
  // `holder`: this process, as the holder of delivery leases (JobRunner::worker_name).
  WebhookDeliverer(JobStore& store, const WebhookSigner& signer,
                   std::vector<std::string> allow_hosts, std::string holder, Metrics& metrics);
  ~WebhookDeliverer();
  WebhookDeliverer(const WebhookDeliverer&) = delete;
  WebhookDeliverer& operator=(const WebhookDeliverer&) = delete;

  void start();
  // Lets attempts in flight end (each is bounded by its timeouts), then returns.
  void stop();

 private:
  void sender_loop();
  WebhookAttempt attempt(const WebhookDelivery& delivery);

  JobStore& store_;
  const WebhookSigner& signer_;
  const std::vector<std::string> allow_hosts_;
  const std::string holder_;
  Metrics& metrics_;
  std::atomic<bool> stopping_{false};
  std::vector<std::thread> senders_;
};

}  // namespace p3d::server
