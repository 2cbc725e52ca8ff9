#include "server/webhooks/webhook_signature.h"

#include <openssl/evp.h>
#include <openssl/hmac.h>

#include "proto/error.h"

namespace p3d::server {
namespace {

std::string base64(const unsigned char* bytes, size_t size) {
  std::string out(4 * ((size + 2) / 3) + 1, '\0');
  const int n = EVP_EncodeBlock(reinterpret_cast<unsigned char*>(out.data()), bytes, int(size));
  out.resize(size_t(n));
  return out;
}

}  // namespace

std::string decode_webhook_secret(const std::string& secret, const std::string& name) {
  const std::string prefix = "whsec_";
  const std::string text =
      secret.compare(0, prefix.size(), prefix) == 0 ? secret.substr(prefix.size()) : secret;
  const auto fail = [&] {
    return Error(ErrorCode::kInvalidArgument,
                 name +
                     ": a secret is whsec_ followed by the base64 of 24 to 64 random bytes"
                     " (e.g. whsec_$(openssl rand -base64 32))");
  };
  if (text.empty() || text.size() % 4 != 0) throw fail();
  std::string key(text.size() / 4 * 3, '\0');
  // EVP_DecodeBlock keeps the padding's zero bytes; the '=' count says how many to drop.
  const int n =
      EVP_DecodeBlock(reinterpret_cast<unsigned char*>(key.data()),
                      reinterpret_cast<const unsigned char*>(text.data()), int(text.size()));
  if (n < 0) throw fail();
  const size_t last = text.find_last_not_of('=');
  if (last == std::string::npos || text.size() - last - 1 > 2) throw fail();
  const size_t padding = text.size() - last - 1;
  key.resize(size_t(n) - padding);
  if (key.size() < 24 || key.size() > 64) throw fail();
  return key;
}

WebhookSigner::WebhookSigner(const std::vector<std::string>& secrets) {
  for (const std::string& secret : secrets) {
    keys_.push_back(decode_webhook_secret(secret, "webhook-secret"));
  }
  if (keys_.empty()) throw Error(ErrorCode::kInvalidArgument, "webhook-secret: none given");
}

std::string WebhookSigner::signature(const std::string& id, int64_t timestamp,
                                     const std::string& body) const {
  const std::string signed_content = id + "." + std::to_string(timestamp) + "." + body;
  std::string header;
  for (const std::string& key : keys_) {
    unsigned char mac[EVP_MAX_MD_SIZE];
    unsigned int mac_size = 0;
    HMAC(EVP_sha256(), key.data(), int(key.size()),
         reinterpret_cast<const unsigned char*>(signed_content.data()), signed_content.size(), mac,
         &mac_size);
    header += (header.empty() ? "v1," : " v1,") + base64(mac, mac_size);
  }
  return header;
}

}  // namespace p3d::server
