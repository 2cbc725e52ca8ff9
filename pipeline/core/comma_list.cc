#include "pipeline/core/comma_list.h"

#include <sstream>

namespace p3d::core {

std::vector<std::string> split_comma_list(const std::string& list) {
  std::vector<std::string> items;
  std::stringstream in(list);
  for (std::string item; std::getline(in, item, ',');) {
    if (!item.empty()) items.push_back(item);
  }
  return items;
}

}  // namespace p3d::core
