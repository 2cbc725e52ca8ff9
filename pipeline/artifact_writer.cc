#include "pipeline/artifact_writer.h"

#include <algorithm>
#include <fstream>

#include <opencv2/imgcodecs.hpp>

#include "proto/error.h"

namespace p3d::pipeline {

namespace fs = std::filesystem;

void ArtifactWriter::bytes(const std::string& name, const std::string& data) {
  const fs::path path = dir_ / name;
  fs::create_directories(path.parent_path());
  const fs::path temp = path.string() + ".partial";
  {
    std::ofstream out(temp, std::ios::binary);
    out.write(data.data(), std::streamsize(data.size()));
    if (!out) throw Error(ErrorCode::kInternal, "cannot write " + temp.string());
  }
  fs::rename(temp, path);
  // A picture a running job rewrites (preview.png) is one artifact.
  if (std::find(written_.begin(), written_.end(), name) == written_.end()) written_.push_back(name);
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
