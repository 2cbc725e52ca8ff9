// Test helper for tests/node/faceapi_parity.mjs: each photo resized to the recognition net's
// 150 x 150 RGB input, written as raw little-endian float32 (HWC) with our descriptor beside it
// (pipeline/scoring/recognition_net.h), so the node script can feed face-api's own
// FaceRecognitionNet the identical input and compare.
//
// usage: recognition_parity_tool OUT_DIR IMAGE...   writes OUT_DIR/<k>.input, OUT_DIR/<k>.ours

#include <filesystem>
#include <fstream>
#include <iostream>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/scoring/recognition_net.h"
#include "proto/error.h"

namespace {

void write_floats(const std::filesystem::path& file, const float* data, size_t count) {
  std::ofstream out(file, std::ios::binary);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(count * 4));
  if (!out) throw std::runtime_error("cannot write " + file.string());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::cerr << "usage: recognition_parity_tool OUT_DIR IMAGE...\n";
    return 2;
  }
  try {
    const std::filesystem::path out = argv[1];
    std::filesystem::create_directories(out);
    for (int k = 2; k < argc; ++k) {
      const cv::Mat image = p3d::core::read_image_file(argv[k], "photo");
      cv::Mat small, rgb;
      cv::resize(image, small, cv::Size(150, 150), 0, 0, cv::INTER_AREA);
      cv::cvtColor(small, rgb, cv::COLOR_BGR2RGB);
      rgb.convertTo(rgb, CV_32FC3);
      const std::vector<float> ours = p3d::scoring::recognition_descriptor_rgb(rgb);
      const std::string stem = std::to_string(k - 2);
      write_floats(out / (stem + ".input"), rgb.ptr<float>(), 150 * 150 * 3);
      write_floats(out / (stem + ".ours"), ours.data(), ours.size());
    }
  } catch (const std::exception& e) {
    std::cerr << "recognition_parity_tool: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
