// Driving-video checks: any bytes as an uploaded video, decoded in its child process under small
// limits. Properties: nothing but kInvalidVideo or kVideoTooLarge escapes, the caller never hangs
// or crashes whatever the decoder does, and decoded frames are 8-bit BGR within the size and
// count limits.

#include <unistd.h>

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "pipeline/core/video_io.h"
#include "proto/error.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace p3d;
  static const std::filesystem::path path =
      std::filesystem::temp_directory_path() / ("p3d_fuzz_video_" + std::to_string(getpid()));
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  VideoLimits limits;
  limits.max_frames = 30;
  limits.max_bytes = 1 << 20;
  core::VideoDecodeOptions options;
  options.max_side = 64;
  options.timeout_seconds = 10;
  try {
    const core::Video video = core::read_video_file(path, "fuzz video", limits, options);
    if (video.frames.empty() || static_cast<int>(video.frames.size()) > limits.max_frames) {
      std::abort();
    }
    for (const cv::Mat& frame : video.frames) {
      if (frame.type() != CV_8UC3 || frame.cols > options.max_side ||
          frame.rows > options.max_side) {
        std::abort();
      }
    }
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kInvalidVideo && e.code() != ErrorCode::kVideoTooLarge) std::abort();
  }
  return 0;
}
