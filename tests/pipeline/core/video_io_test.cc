#include "pipeline/core/video_io.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "proto/error.h"

namespace p3d::core {
namespace {

namespace fs = std::filesystem;

fs::path temp_file(const std::string& name) {
  return fs::temp_directory_path() / ("p3d_video_test_" + std::to_string(getpid()) + "_" + name);
}

// A WebM (VP8) clip of `frames` frames: a square moving across a grey background.
fs::path write_clip(const std::string& name, int frames, cv::Size size = {160, 120}) {
  const fs::path path = temp_file(name);
  cv::VideoWriter writer(path.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('V', 'P', '8', '0'),
                         25, size);
  EXPECT_TRUE(writer.isOpened());
  for (int i = 0; i < frames; ++i) {
    cv::Mat frame(size, CV_8UC3, cv::Scalar(90, 100, 110));
    cv::rectangle(frame, cv::Rect(5 + 4 * i, 30, 30, 30), cv::Scalar(20, 220, 240), cv::FILLED);
    writer.write(frame);
  }
  writer.release();
  return path;
}

void write_bytes(const fs::path& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary) << bytes;
}

ErrorCode code_of(const fs::path& path, const VideoLimits& limits = {},
                  const VideoDecodeOptions& options = {}) {
  try {
    read_video_file(path, "driving video", limits, options);
  } catch (const Error& e) {
    return e.code();
  }
  return ErrorCode::kInternal;  // no error at all
}

TEST(VideoIoTest, SniffsContainersFromTheirBytes) {
  EXPECT_EQ(sniff_video_type(std::string("\x00\x00\x00\x18"
                                         "ftypmp42\x00\x00\x00\x00",
                                         16)),
            VideoType::kIsoMedia);
  EXPECT_EQ(sniff_video_type(std::string("\x00\x00\x00\x08"
                                         "wide\x00\x00\x00\x00",
                                         12)),
            VideoType::kIsoMedia);
  EXPECT_EQ(sniff_video_type("\x1A\x45\xDF\xA3\x9F\x42\x86\x81"), VideoType::kMatroska);
  EXPECT_EQ(sniff_video_type("\x89PNG\r\n\x1a\n\0\0\0\rIHDR"), VideoType::kUnknown);
  EXPECT_EQ(sniff_video_type("ftyp"), VideoType::kUnknown);
}

TEST(VideoIoTest, DecodesEveryFrameAndScalesThemDown) {
  const fs::path clip = write_clip("ok.webm", 20);
  const Video video = read_video_file(clip, "driving video");
  EXPECT_EQ(video.frames.size(), 20u);
  EXPECT_NEAR(video.fps, 25, 1e-6);
  EXPECT_EQ(video.width, 160);
  EXPECT_EQ(video.frames[0].size(), cv::Size(160, 120));
  EXPECT_EQ(video.frames[0].type(), CV_8UC3);
  // The square moves: frame 19 differs from frame 0 where it was.
  EXPECT_GT(cv::norm(video.frames[0], video.frames[19], cv::NORM_L1), 1e5);
  VideoDecodeOptions small;
  small.max_side = 64;
  const Video scaled = read_video_file(clip, "driving video", {}, small);
  EXPECT_EQ(scaled.frames[0].cols, 64);
  EXPECT_EQ(scaled.frames[0].rows, 48);
  fs::remove(clip);
}

TEST(VideoIoTest, LimitsAreVideoTooLarge) {
  const fs::path clip = write_clip("limits.webm", 20);
  VideoLimits frames;
  frames.max_frames = 10;
  EXPECT_EQ(code_of(clip, frames), ErrorCode::kVideoTooLarge);
  VideoLimits bytes;
  bytes.max_bytes = 100;
  EXPECT_EQ(code_of(clip, bytes), ErrorCode::kVideoTooLarge);
  VideoLimits pixels;
  pixels.max_pixels = 100 * 100;
  EXPECT_EQ(code_of(clip, pixels), ErrorCode::kVideoTooLarge);
  VideoLimits seconds;
  seconds.max_seconds = 0.4;  // 10 frames at 25 fps
  EXPECT_EQ(code_of(clip, seconds), ErrorCode::kVideoTooLarge);
  fs::remove(clip);
}

TEST(VideoIoTest, BadFilesAreInvalidVideoAndNeverCrashTheCaller) {
  const fs::path text = temp_file("text.mp4");
  write_bytes(text, "this is not a video at all, whatever its name says\n");
  EXPECT_EQ(code_of(text), ErrorCode::kInvalidVideo);
  // A container header with garbage behind it, and a real clip cut short.
  const fs::path garbage = temp_file("garbage.mp4");
  std::string bytes(
      "\x00\x00\x00\x18"
      "ftypisom\x00\x00\x02\x00isomiso2",
      24);
  for (int i = 0; i < 5000; ++i) bytes.push_back(static_cast<char>((i * 7919) % 251));
  write_bytes(garbage, bytes);
  EXPECT_EQ(code_of(garbage), ErrorCode::kInvalidVideo);
  const fs::path clip = write_clip("cut.webm", 20);
  std::string whole;
  {
    std::ifstream in(clip, std::ios::binary);
    whole.assign(std::istreambuf_iterator<char>(in), {});
  }
  const fs::path cut = temp_file("cut_short.webm");
  write_bytes(cut, whole.substr(0, 120));
  EXPECT_EQ(code_of(cut), ErrorCode::kInvalidVideo);
  EXPECT_EQ(code_of(temp_file("missing.webm")), ErrorCode::kInvalidVideo);
  // Found by fuzzing: a frame OpenCV's backend throws on (the decoding child aborted).
  try {
    read_video_file(P3D_SOURCE_DIR "/tests/fuzz/corpus/video/found_damaged_frame.webm", "video",
                    {});
    ADD_FAILURE() << "a damaged frame was decoded";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidVideo);
    EXPECT_NE(std::string(e.what()).find("damaged frame"), std::string::npos) << e.what();
  }
  // A decoder that overruns its deadline is stopped: the video is refused, the caller goes on.
  VideoDecodeOptions hurried;
  hurried.timeout_seconds = 1e-4;
  EXPECT_EQ(code_of(clip, {}, hurried), ErrorCode::kInvalidVideo);
  for (const fs::path& p : {text, garbage, clip, cut}) fs::remove(p);
}

TEST(VideoIoTest, ReadsTheSharedTalkingHeadClips) {
  const fs::path video = fs::path(P3D_SOURCE_DIR) / "../shared/data/videos/talking_woman_dagan.mp4";
  if (!fs::exists(video)) GTEST_SKIP() << "research data not present";
  const Video v = read_video_file(video, "driving video");
  EXPECT_EQ(v.frames.size(), 184u);
  EXPECT_NEAR(v.fps, 25, 0.01);
  EXPECT_EQ(v.frames[0].size(), cv::Size(256, 256));
}

}  // namespace
}  // namespace p3d::core
