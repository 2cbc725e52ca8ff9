#pragma once
// Case folding for the protocol's case-insensitive tokens (URL schemes and hosts, HTTP header
// names, parameters and preferences): A-Z only, whatever the process's locale.

#include <string>

namespace p3d {

inline std::string ascii_lower(std::string text) {
  for (char& c : text) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return text;
}

}  // namespace p3d
