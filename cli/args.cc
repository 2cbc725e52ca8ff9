#include "cli/args.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>

#include "pipeline/core/comma_list.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

[[noreturn]] void fail(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, message);
}

}  // namespace

void Args::parse(const std::set<std::string>& valued_flags, const std::set<std::string>& switches) {
  for (size_t i = 0; i < argv_.size(); ++i) {
    const std::string& arg = argv_[i];
    if (arg == "--help" || arg == "-h") {
      help_ = true;
      continue;
    }
    if (arg.size() < 3 || arg.compare(0, 2, "--") != 0) {
      positionals_.push_back(arg);
      continue;
    }
    std::string name = arg.substr(2);
    std::optional<std::string> inline_value;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      inline_value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    if (switches.count(name)) {
      if (inline_value) fail("--" + name + " takes no value");
      values_[name].push_back("true");
    } else if (valued_flags.count(name)) {
      if (inline_value) {
        values_[name].push_back(*inline_value);
      } else if (i + 1 < argv_.size()) {
        values_[name].push_back(argv_[++i]);
      } else {
        fail("--" + name + " needs a value");
      }
    } else {
      fail("unknown flag --" + name);
    }
  }
}

std::optional<std::string> Args::value(const std::string& flag) const {
  const auto it = values_.find(flag);
  if (it == values_.end()) return std::nullopt;
  return it->second.back();
}

std::vector<std::string> Args::values(const std::string& flag) const {
  const auto it = values_.find(flag);
  return it == values_.end() ? std::vector<std::string>{} : it->second;
}

std::string Args::value_or(const std::string& flag, const std::string& fallback) const {
  return value(flag).value_or(fallback);
}

std::vector<std::string> Args::list_or(const std::string& flag, const std::string& fallback) const {
  return core::split_comma_list(value_or(flag, fallback));
}

int Args::int_or(const std::string& flag, int fallback, int min, int max) const {
  const std::optional<std::string> text = value(flag);
  if (!text) return fallback;
  char* end = nullptr;
  errno = 0;
  const long parsed = std::strtol(text->c_str(), &end, 10);
  if (errno || end == text->c_str() || *end || parsed < min || parsed > max) {
    fail("--" + flag + " must be an integer in [" + std::to_string(min) + ", " +
         std::to_string(max) + "], got '" + *text + "'");
  }
  return int(parsed);
}

double Args::double_or(const std::string& flag, double fallback, double min, double max) const {
  const std::optional<std::string> text = value(flag);
  if (!text) return fallback;
  char* end = nullptr;
  errno = 0;
  const double parsed = std::strtod(text->c_str(), &end);
  if (errno || end == text->c_str() || *end || !std::isfinite(parsed) || parsed < min ||
      parsed > max) {
    fail("--" + flag + " must be a number in [" + std::to_string(min) + ", " + std::to_string(max) +
         "], got '" + *text + "'");
  }
  return parsed;
}

void Args::expect_positionals(size_t min, size_t max, const std::string& what) const {
  if (positionals_.size() < min || positionals_.size() > max) fail("expected " + what);
}

}  // namespace p3d::cli
