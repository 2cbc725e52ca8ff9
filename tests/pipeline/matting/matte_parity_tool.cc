// Test helper for tests/node/matte_parity.mjs: each photo prepared as person_matte prepares it
// (pipeline/matting/person_matte.h), written as raw little-endian float32 (RGB, HWC, [0, 1])
// with our runtime's matte beside it and a manifest of how the network ran, so the node script
// can run rvm.json in @tensorflow/tfjs on the identical input and compare.
//
// usage: matte_parity_tool OUT_DIR IMAGE...   writes OUT_DIR/<k>.input, <k>.ours, <k>.json

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/core/process_setup.h"
#include "pipeline/matting/person_matte.h"

namespace {

void write_floats(const std::filesystem::path& file, const cv::Mat& m) {
  std::ofstream out(file, std::ios::binary);
  out.write(reinterpret_cast<const char*>(m.ptr<float>()),
            static_cast<std::streamsize>(m.total() * m.elemSize()));
  if (!out) throw std::runtime_error("cannot write " + file.string());
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 3) {
    std::cerr << "usage: matte_parity_tool OUT_DIR IMAGE...\n";
    return 2;
  }
  try {
    p3d::core::setup_process({});  // the product's threads and malloc settings, for its timing
    const std::filesystem::path out = argv[1];
    std::filesystem::create_directories(out);
    for (int k = 2; k < argc; ++k) {
      const cv::Mat image = p3d::core::read_image_file(argv[k], "photo");
      const p3d::matting::MatteRun run = p3d::matting::matte_run(image.size());
      const cv::Mat rgb = p3d::matting::network_input(image, run);
      const auto start = std::chrono::steady_clock::now();
      const cv::Mat ours = p3d::matting::network_matte(rgb, run);
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
              .count();
      const std::string stem = std::to_string(k - 2);
      write_floats(out / (stem + ".input"), rgb);
      write_floats(out / (stem + ".ours"), ours);
      std::ofstream(out / (stem + ".json")) << nlohmann::json{
          {"photo", argv[k]},
          {"height", run.input.height},
          {"width", run.input.width},
          {"downsample_ratio", run.downsample_ratio},
          {"ms", ms}}.dump();
    }
  } catch (const std::exception& e) {
    std::cerr << "matte_parity_tool: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
