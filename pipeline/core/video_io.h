#pragma once
// Reading untrusted driving videos (MP4, MOV, WebM). The container is sniffed from the bytes,
// and the decoding itself (OpenCV's FFmpeg backend) runs in a child process with a deadline, a
// CPU-time limit and a memory limit, so that a hostile file can neither hang nor crash the
// process that asked: a child that dies, overruns or breaks a limit is an error naming the
// video, never a crash. Frames come back scaled down to a working size.

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <opencv2/core.hpp>

#include "proto/job.h"

namespace p3d::core {

enum class VideoType { kUnknown, kIsoMedia /* MP4, MOV */, kMatroska /* WebM, MKV */ };

struct VideoDecodeOptions {
  int max_side = 512;            // frames are scaled down to at most this long side
  double timeout_seconds = 120;  // the whole decoding, wall clock
};

struct Video {
  double fps = 0;               // the container's frame rate (25 when it gives none)
  int width = 0, height = 0;    // of the source frames
  std::vector<cv::Mat> frames;  // 8-bit BGR, long side at most VideoLimits::max_side
};

VideoType sniff_video_type(std::string_view bytes);

// Decodes every frame. `label` names the video in error messages ("driving video"). Throws
// p3d::Error: kInvalidVideo (not a video, undecodable, no frame, the decoder crashed or
// overran its deadline), kVideoTooLarge (bytes, pixels, frames or seconds over the limits).
Video read_video_file(const std::filesystem::path& path, const std::string& label,
                      const VideoLimits& limits = {}, const VideoDecodeOptions& options = {});

}  // namespace p3d::core
