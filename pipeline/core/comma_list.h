#pragma once
// "a,b,,c" -> {"a", "b", "c"}: the one reader of the comma-separated lists that flags and
// feature-network names carry.

#include <string>
#include <vector>

namespace p3d::core {

// The items of a comma-separated list, empty items dropped.
std::vector<std::string> split_comma_list(const std::string& list);

}  // namespace p3d::core
