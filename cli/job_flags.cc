#include "cli/job_flags.h"

#include <filesystem>
#include <fstream>

#include "pipeline/face/face_detector.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// 68 points from a text file of "x y" lines or a JSON array of [x, y] pairs.
json landmarks_file(const std::string& path) {
  if (fs::path(path).extension() == ".json") {
    std::ifstream in(path);
    if (!in) throw Error(ErrorCode::kInvalidArgument, "cannot read landmarks file " + path);
    const json parsed = json::parse(in, nullptr, /*allow_exceptions=*/false);
    if (parsed.is_discarded()) throw Error(ErrorCode::kInvalidArgument, path + " is not JSON");
    return parsed;
  }
  return face::read_landmarks_txt(path);
}

}  // namespace

JobParams job_params_from_flags(const Args& args) {
  json p = json::object();
  auto number = [&](const char* flag, const char* field) {
    if (const auto v = args.value(flag)) {
      try {
        p[field] = json::parse(*v);
      } catch (const json::exception&) {
        throw Error(ErrorCode::kInvalidArgument, std::string("--") + flag + " must be a number");
      }
    }
  };
  if (const auto preset = args.value("preset")) p["preset"] = *preset;
  number("seed", "seed");
  number("style-weight", "style_weight");
  number("content-weight", "content_weight");
  number("scale", "geometry_scale");
  number("likeness-floor", "likeness_floor");
  number("iterations", "iterations");
  number("view-size", "view_size");
  number("texture-size", "texture_size");
  number("portrait-guide-weight", "portrait_guide_weight");
  if (args.has("no-portrait")) p["portrait"] = false;
  if (args.has("no-bust")) p["bust"] = false;
  if (const auto f = args.value("content-landmarks")) p["content_landmarks"] = landmarks_file(*f);
  if (const auto f = args.value("style-landmarks")) p["style_landmarks"] = landmarks_file(*f);
  return parse_job_params(p);
}

std::vector<std::pair<std::string, std::string>> pair_flags(const Args& args) {
  std::vector<std::pair<std::string, std::string>> pairs;
  for (const std::string& pair : args.values("pair")) {
    const size_t colon = pair.find(':');
    if (colon == std::string::npos || colon == 0 || colon + 1 == pair.size()) {
      throw Error(ErrorCode::kInvalidArgument, "--pair must be CONTENT:STYLE, got '" + pair + "'");
    }
    pairs.emplace_back(pair.substr(0, colon), pair.substr(colon + 1));
  }
  return pairs;
}

}  // namespace p3d::cli
