#include "proto/http_url.h"

#include <arpa/inet.h>

#include <algorithm>
#include <cctype>

#include "proto/ascii.h"
#include "proto/error.h"

namespace p3d {
namespace {

[[noreturn]] void bad(const std::string& field, const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, field + ": " + message);
}

bool is_host_name(const std::string& host) {
  return !host.empty() && host.size() <= 253 && std::all_of(host.begin(), host.end(), [](char c) {
    return std::isalnum(uint8_t(c)) || c == '-' || c == '.';
  });
}

}  // namespace

HttpUrl parse_http_url(const std::string& text, const std::string& field) {
  if (text.size() > 2000) bad(field, "must be at most 2000 characters");
  if (!std::all_of(text.begin(), text.end(), [](char c) { return c > 32 && c < 127; })) {
    bad(field, "must be a URL of printable ASCII characters without spaces");
  }
  HttpUrl url;
  const size_t colon = text.find("://");
  url.scheme = ascii_lower(text.substr(0, colon));
  if (colon == std::string::npos || (url.scheme != "http" && url.scheme != "https")) {
    bad(field, "must be an http:// or https:// URL");
  }
  if (text.find('#') != std::string::npos) bad(field, "must not have a #fragment");
  const size_t authority_at = colon + 3;
  const size_t target_at = text.find_first_of("/?", authority_at);
  const std::string authority = text.substr(authority_at, target_at - authority_at);
  if (authority.find('@') != std::string::npos) bad(field, "must not carry a user or password");
  std::string port;
  bool has_port = false;
  if (!authority.empty() && authority[0] == '[') {
    const size_t close = authority.find(']');
    url.host = ascii_lower(authority.substr(1, close == std::string::npos ? close : close - 1));
    in6_addr ignored;
    if (close == std::string::npos || inet_pton(AF_INET6, url.host.c_str(), &ignored) != 1) {
      bad(field, "has a malformed [IPv6] host");
    }
    const std::string rest = authority.substr(close + 1);
    if (!rest.empty() && rest[0] != ':') bad(field, "has a malformed [IPv6] host");
    has_port = !rest.empty();
    if (has_port) port = rest.substr(1);
  } else {
    const size_t port_at = authority.find(':');
    url.host = ascii_lower(authority.substr(0, port_at));
    if (!is_host_name(url.host)) bad(field, "must name a host");
    has_port = port_at != std::string::npos;
    if (has_port) port = authority.substr(port_at + 1);
  }
  url.port = url.scheme == "https" ? 443 : 80;
  if (has_port) {
    const bool digits =
        !port.empty() && port.size() <= 5 &&
        std::all_of(port.begin(), port.end(), [](char c) { return std::isdigit(uint8_t(c)); });
    if (!digits || std::stoi(port) < 1 || std::stoi(port) > 65535) {
      bad(field, "has a port outside [1, 65535]");
    }
    url.port = std::stoi(port);
  }
  url.target = target_at == std::string::npos ? "/" : text.substr(target_at);
  if (url.target[0] == '?') url.target = "/" + url.target;
  return url;
}

}  // namespace p3d
