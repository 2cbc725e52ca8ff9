#pragma once
// Absolute http and https URLs, as a job's webhook names one: parsed strictly enough that the
// server connects to exactly the host it checked (server/webhooks/webhook_destination.h).

#include <string>

namespace p3d {

struct HttpUrl {
  std::string scheme;  // "http" or "https"
  std::string host;    // lowercase; an IPv6 literal without its brackets
  int port = 0;        // the scheme's default when the URL names none
  std::string target;  // path and query, at least "/"
};

// Throws p3d::Error(kInvalidArgument) whose message starts with `field`: not http(s), no host,
// a user:password part or a fragment, a bad port, spaces or control characters, over 2000
// characters.
HttpUrl parse_http_url(const std::string& text, const std::string& field);

}  // namespace p3d
