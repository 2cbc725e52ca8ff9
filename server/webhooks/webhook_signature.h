#pragma once
// Webhook signatures per the Standard Webhooks specification (standardwebhooks.com):
//   webhook-signature: v1,<base64 HMAC-SHA256(secret, "<webhook-id>.<webhook-timestamp>.<body>")>
// Secrets are "whsec_" + base64 of 24 to 64 random bytes (the prefix is optional). With several
// secrets (rotation) the header carries one signature per secret, space-separated, and a
// receiver that knows any one of them accepts the call.

#include <cstdint>
#include <string>
#include <vector>

namespace p3d::server {

// The key bytes of a secret. Throws p3d::Error(kInvalidArgument) naming `name` when it is not
// base64 or its key is outside 24..64 bytes.
std::string decode_webhook_secret(const std::string& secret, const std::string& name);

class WebhookSigner {
 public:
  // `secrets` as decode_webhook_secret takes them; at least one.
  explicit WebhookSigner(const std::vector<std::string>& secrets);
  // The webhook-signature header's value for one attempt.
  std::string signature(const std::string& id, int64_t timestamp, const std::string& body) const;

 private:
  std::vector<std::string> keys_;
};

}  // namespace p3d::server
