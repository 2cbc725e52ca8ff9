#include "pipeline/artifact_writer.h"

#include <algorithm>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "proto/error.h"

namespace p3d::pipeline {

namespace fs = std::filesystem;

fs::path ArtifactWriter::scratch_path(const std::string& name) const {
  const fs::path path = dir_ / name;
  fs::create_directories(path.parent_path());
  // The extension stays last: encoders choose the format by it.
  return path.parent_path() / (path.stem().string() + ".partial" + path.extension().string());
}

void ArtifactWriter::publish_file(const fs::path& scratch, const std::string& name) {
  fs::rename(scratch, dir_ / name);
  // A picture a running job rewrites (preview.png) is one artifact.
  if (std::find(written_.begin(), written_.end(), name) == written_.end()) written_.push_back(name);
}

void ArtifactWriter::bytes(const std::string& name, const std::string& data) {
  const fs::path temp = scratch_path(name);
  {
    std::ofstream out(temp, std::ios::binary);
    out.write(data.data(), std::streamsize(data.size()));
    if (!out) throw Error(ErrorCode::kInternal, "cannot write " + temp.string());
  }
  publish_file(temp, name);
}

void ArtifactWriter::png(const std::string& name, const cv::Mat& image) {
  std::vector<uchar> encoded;
  if (!cv::imencode(".png", image, encoded)) {
    throw Error(ErrorCode::kInternal, "cannot encode " + name);
  }
  bytes(name, std::string(encoded.begin(), encoded.end()));
}

void ArtifactWriter::json_file(const std::string& name, const nlohmann::json& value) {
  bytes(name, value.dump(2) + "\n");
}

}  // namespace p3d::pipeline
