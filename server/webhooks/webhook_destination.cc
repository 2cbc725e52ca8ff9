#include "server/webhooks/webhook_destination.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <algorithm>
#include <cstring>
#include <memory>

#include "proto/error.h"

namespace p3d::server {
namespace {

struct Range4 {
  uint32_t base;
  int bits;
};

constexpr uint32_t ip4(int a, int b, int c, int d) {
  return uint32_t(a) << 24 | uint32_t(b) << 16 | uint32_t(c) << 8 | uint32_t(d);
}

constexpr Range4 kInternal4[] = {
    {ip4(0, 0, 0, 0), 8},    {ip4(10, 0, 0, 0), 8},     {ip4(100, 64, 0, 0), 10},
    {ip4(127, 0, 0, 0), 8},  {ip4(169, 254, 0, 0), 16}, {ip4(172, 16, 0, 0), 12},
    {ip4(192, 0, 0, 0), 24}, {ip4(192, 168, 0, 0), 16}, {ip4(198, 18, 0, 0), 15},
    {ip4(224, 0, 0, 0), 4},  {ip4(240, 0, 0, 0), 4},
};

bool is_internal4(uint32_t address) {
  return std::any_of(std::begin(kInternal4), std::end(kInternal4), [&](const Range4& r) {
    return (address >> (32 - r.bits)) == (r.base >> (32 - r.bits));
  });
}

bool is_internal6(const in6_addr& a) {
  const uint8_t* b = a.s6_addr;
  static const uint8_t kZero[16] = {};
  const auto v4 = [&] { return ip4(b[12], b[13], b[14], b[15]); };
  if (std::memcmp(b, kZero, 15) == 0 && b[15] <= 1) return true;  // :: and ::1
  if (std::memcmp(b, kZero, 10) == 0 && b[10] == 0xff && b[11] == 0xff) {
    return is_internal4(v4());  // ::ffff:a.b.c.d
  }
  static const uint8_t kNat64[12] = {0, 0x64, 0xff, 0x9b};
  if (std::memcmp(b, kNat64, 12) == 0) return is_internal4(v4());  // 64:ff9b::a.b.c.d
  return (b[0] & 0xfe) == 0xfc ||                                  // fc00::/7 unique local
         (b[0] == 0xfe && (b[1] & 0xc0) == 0x80) ||                // fe80::/10 link-local
         (b[0] == 0xfe && (b[1] & 0xc0) == 0xc0) ||                // fec0::/10 old site-local
         b[0] == 0xff;                                             // multicast
}

}  // namespace

bool is_internal_address(const std::string& numeric) {
  in_addr a4;
  in6_addr a6;
  if (inet_pton(AF_INET, numeric.c_str(), &a4) == 1) return is_internal4(ntohl(a4.s_addr));
  if (inet_pton(AF_INET6, numeric.c_str(), &a6) == 1) return is_internal6(a6);
  return false;
}

std::string webhook_address(const HttpUrl& url, const std::vector<std::string>& allow_hosts,
                            const std::string& field) {
  if (std::find(allow_hosts.begin(), allow_hosts.end(), url.host) != allow_hosts.end()) return "";
  addrinfo hints{};
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const int rc = getaddrinfo(url.host.c_str(), nullptr, &hints, &found);
  if (rc != 0) {
    throw Error(ErrorCode::kUnavailable,
                field + ": the host " + url.host + " does not resolve (" + gai_strerror(rc) + ")");
  }
  const std::unique_ptr<addrinfo, decltype(&freeaddrinfo)> owned(found, freeaddrinfo);
  std::string first;
  for (const addrinfo* ai = found; ai; ai = ai->ai_next) {
    char text[INET6_ADDRSTRLEN] = "";
    const void* address =
        ai->ai_family == AF_INET
            ? static_cast<const void*>(&reinterpret_cast<const sockaddr_in*>(ai->ai_addr)->sin_addr)
            : static_cast<const void*>(
                  &reinterpret_cast<const sockaddr_in6*>(ai->ai_addr)->sin6_addr);
    if ((ai->ai_family != AF_INET && ai->ai_family != AF_INET6) ||
        !inet_ntop(ai->ai_family, address, text, sizeof(text))) {
      continue;
    }
    if (is_internal_address(text)) {
      throw Error(ErrorCode::kInvalidArgument,
                  field + ": " + url.host +
                      " is a loopback, private, link-local or metadata address" +
                      (url.host == text ? "" : std::string(" (") + text + ")") +
                      "; the service calls only public hosts and those of --webhook-allow-hosts");
    }
    if (first.empty()) first = text;
  }
  if (first.empty()) {
    throw Error(ErrorCode::kUnavailable, field + ": the host " + url.host + " has no address");
  }
  return first;
}

}  // namespace p3d::server
