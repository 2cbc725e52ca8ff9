#pragma once
// Writes result files into an output folder, each under a temporary name and then renamed, so
// a reader (the service, a person watching the folder) never sees half a file.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace p3d::pipeline {

class ArtifactWriter {
 public:
  explicit ArtifactWriter(std::filesystem::path dir) : dir_(std::move(dir)) {}

  // `name` is relative to the folder and may hold subfolders. Throw p3d::Error(kInternal)
  // when the file cannot be written or the image not encoded. Writing a name again replaces the
  // file (by rename, as always).
  void bytes(const std::string& name, const std::string& data);
  void png(const std::string& name, const cv::Mat& image);
  void json_file(const std::string& name, const nlohmann::json& value);
  // For a file another library writes itself (a video encoder): where to write it, then
  // publish_file() renames it to `name`.
  std::filesystem::path scratch_path(const std::string& name) const;
  void publish_file(const std::filesystem::path& scratch, const std::string& name);

  // The names written so far, in the order of their first write.
  const std::vector<std::string>& written() const { return written_; }

 private:
  std::filesystem::path dir_;
  std::vector<std::string> written_;
};

}  // namespace p3d::pipeline
