#pragma once
// Which hosts a webhook may call. A job's webhook is a request the service makes on a client's
// behalf, from inside its network: a URL whose host is (or resolves to) a loopback, private,
// link-local or cloud-metadata address would let any client reach what only the service can.
// Such URLs are refused at submission and again before every attempt (DNS answers change), and
// an attempt connects to the address that was checked, never to a second lookup's answer.
// Hosts named in --webhook-allow-hosts skip the check (a receiver on the service's own network).

#include <string>
#include <vector>

#include "proto/http_url.h"

namespace p3d::server {

// True for a numeric IPv4 or IPv6 address a webhook must not reach: unspecified, loopback,
// private (10/8, 172.16/12, 192.168/16, fc00::/7), link-local (169.254/16, where clouds serve
// instance metadata, and fe80::/10), shared 100.64/10 (some clouds' metadata), benchmarking,
// reserved, multicast and broadcast ranges, and IPv4 addresses wrapped in IPv6 (::ffff:0:0/96,
// 64:ff9b::/96) by their IPv4 address. False for anything else, text that is no address included.
bool is_internal_address(const std::string& numeric);

// The numeric address an attempt to call `url` connects to; "" when its host is allowed by name
// (connect as usual). Throws p3d::Error whose message starts with `field`: kInvalidArgument when
// the host resolves to an internal address (any of its addresses), kUnavailable when it does
// not resolve.
std::string webhook_address(const HttpUrl& url, const std::vector<std::string>& allow_hosts,
                            const std::string& field);

}  // namespace p3d::server
