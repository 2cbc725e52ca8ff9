#include "pipeline/core/video_io.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>

#include <opencv2/videoio.hpp>

#include "proto/error.h"

#if defined(__SANITIZE_ADDRESS__)
#define P3D_ADDRESS_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define P3D_ADDRESS_SANITIZER 1
#endif
#endif
#ifdef P3D_ADDRESS_SANITIZER
#include <sanitizer/common_interface_defs.h>
#endif

namespace p3d::core {
namespace {

// What a decoder may map beyond what the process had when it forked.
constexpr rlim_t kDecoderMemory = rlim_t{2} << 30;

// What the child sends, in order: one StreamInfo, then a FrameHeader and its BGR bytes per
// frame, then a FrameHeader with width 0 whose height is an End code.
struct StreamInfo {
  double fps;
  int32_t width, height;
};
struct FrameHeader {
  int32_t width, height;
};
enum End : int32_t {
  kEndOk = 0,
  kEndUnopened = 1,
  kEndTooManyPixels = 2,
  kEndTooManyFrames = 3,
  kEndTooLong = 4,
  kEndDamaged = 5
};

bool write_all(int fd, const void* data, size_t size) {
  const auto* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t n = ::write(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

// Box-filter shrink in plain loops: the child must not use OpenCV's thread pool or OpenMP,
// whose state a forked child inherits without the threads behind it.
cv::Mat shrink(const cv::Mat& frame, int max_side) {
  const int side = std::max(frame.cols, frame.rows);
  if (side <= max_side) return frame;
  const double s = double(max_side) / side;
  const int w = std::max(1, int(frame.cols * s)), h = std::max(1, int(frame.rows * s));
  cv::Mat out(h, w, CV_8UC3);
  for (int y = 0; y < h; ++y) {
    const int y0 = y * frame.rows / h, y1 = std::max(y0 + 1, (y + 1) * frame.rows / h);
    for (int x = 0; x < w; ++x) {
      const int x0 = x * frame.cols / w, x1 = std::max(x0 + 1, (x + 1) * frame.cols / w);
      int sum[3] = {0, 0, 0};
      for (int v = y0; v < y1; ++v) {
        const uint8_t* row = frame.ptr<uint8_t>(v);
        for (int u = x0; u < x1; ++u) {
          for (int k = 0; k < 3; ++k) sum[k] += row[3 * u + k];
        }
      }
      const int n = (y1 - y0) * (x1 - x0);
      for (int k = 0; k < 3; ++k) out.ptr<uint8_t>(y)[3 * x + k] = uint8_t(sum[k] / n);
    }
  }
  return out;
}

[[noreturn]] void decode_in_child(const std::filesystem::path& path, const VideoLimits& limits,
                                  const VideoDecodeOptions& options, int fd) {
#ifdef P3D_ADDRESS_SANITIZER
  // This child is the sandbox for hostile video: a memory error inside the decoder kills it
  // and the parent answers invalid_video. Debian's OpenCV 4.6 FFmpeg backend over-reads a frame
  // buffer in VideoCapture::retrieve on some corrupt streams (found by fuzz_video); the report
  // is still printed, but the fuzzer's own death callback, inherited by fork, would record the
  // contained death as a crash of the fuzzed process.
  __sanitizer_set_death_callback([] { ::_exit(3); });
#endif
  rlimit cpu{static_cast<rlim_t>(options.timeout_seconds) + 1,
             static_cast<rlim_t>(options.timeout_seconds) + 2};
  setrlimit(RLIMIT_CPU, &cpu);
#ifndef P3D_ADDRESS_SANITIZER  // AddressSanitizer reserves terabytes of address space
  // The child starts with the parent's mappings (a worker's model weights and thread stacks).
  long pages = 0;
  std::ifstream("/proc/self/statm") >> pages;
  const rlim_t cap =
      static_cast<rlim_t>(pages) * static_cast<rlim_t>(::sysconf(_SC_PAGESIZE)) + kDecoderMemory;
  rlimit memory{cap, cap};
  setrlimit(RLIMIT_AS, &memory);
#endif
  const auto end = [&](End code) {
    const FrameHeader last{0, code};
    write_all(fd, &last, sizeof last);
    ::_exit(0);
  };
  // OpenCV's FFmpeg backend throws on some damaged frames (a cv::Exception from converting the
  // frame, found by fuzzing): the child then aborted, and the caller read a decoder that stopped.
  try {
    cv::VideoCapture capture;
    if (!capture.open(path.string(), cv::CAP_FFMPEG) || !capture.isOpened()) {
      const StreamInfo none{0, 0, 0};
      write_all(fd, &none, sizeof none);
      end(kEndUnopened);
    }
    const StreamInfo info{capture.get(cv::CAP_PROP_FPS),
                          static_cast<int32_t>(capture.get(cv::CAP_PROP_FRAME_WIDTH)),
                          static_cast<int32_t>(capture.get(cv::CAP_PROP_FRAME_HEIGHT))};
    if (!write_all(fd, &info, sizeof info)) ::_exit(1);
    const double fps =
        std::isfinite(info.fps) && info.fps >= 1 && info.fps <= 240 ? info.fps : 25.0;
    cv::Mat frame;
    for (int count = 0; capture.read(frame);) {
      if (frame.empty()) continue;
      if (static_cast<int64_t>(frame.cols) * frame.rows > limits.max_pixels) end(kEndTooManyPixels);
      if (++count > limits.max_frames) end(kEndTooManyFrames);
      if (count > limits.max_seconds * fps + 1) end(kEndTooLong);
      if (frame.type() != CV_8UC3) continue;  // the backend converts to BGR; anything else is odd
      const cv::Mat small = shrink(frame, options.max_side);
      const FrameHeader header{small.cols, small.rows};
      if (!write_all(fd, &header, sizeof header)) ::_exit(1);
      for (int y = 0; y < small.rows; ++y) {
        if (!write_all(fd, small.ptr(y), small.cols * 3u)) ::_exit(1);
      }
    }
  } catch (const std::exception&) {
    end(kEndDamaged);
  }
  end(kEndOk);
  ::_exit(0);  // end() exits; this tells the compiler so
}

// Reads exactly `size` bytes before the deadline; false on end of stream or time-out.
bool read_all(int fd, void* data, size_t size, std::chrono::steady_clock::time_point deadline) {
  auto* p = static_cast<char*>(data);
  while (size > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                          deadline - std::chrono::steady_clock::now())
                          .count();
    if (left <= 0) return false;
    pollfd poller{fd, POLLIN, 0};
    const int ready = ::poll(&poller, 1, static_cast<int>(std::min<long long>(left, 1000)));
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0) continue;
    const ssize_t n = ::read(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    size -= static_cast<size_t>(n);
  }
  return true;
}

}  // namespace

VideoType sniff_video_type(std::string_view bytes) {
  if (bytes.size() >= 4 && static_cast<uint8_t>(bytes[0]) == 0x1A &&
      static_cast<uint8_t>(bytes[1]) == 0x45 && static_cast<uint8_t>(bytes[2]) == 0xDF &&
      static_cast<uint8_t>(bytes[3]) == 0xA3) {
    return VideoType::kMatroska;
  }
  // ISO base media: a box size, then its type; files start with ftyp (QuickTime files may
  // start with another top-level box).
  if (bytes.size() >= 12) {
    const std::string_view box = bytes.substr(4, 4);
    for (const char* type : {"ftyp", "moov", "mdat", "wide", "free", "skip"}) {
      if (box == type) return VideoType::kIsoMedia;
    }
  }
  return VideoType::kUnknown;
}

Video read_video_file(const std::filesystem::path& path, const std::string& label,
                      const VideoLimits& limits, const VideoDecodeOptions& options) {
  const auto invalid = [&](const std::string& why) {
    return Error(ErrorCode::kInvalidVideo, label + " " + why);
  };
  const auto too_large = [&](const std::string& why) {
    return Error(ErrorCode::kVideoTooLarge, label + " " + why);
  };
  std::error_code ec;
  const auto bytes = std::filesystem::file_size(path, ec);
  if (ec) throw invalid("cannot be read");
  if (static_cast<int64_t>(bytes) > limits.max_bytes) {
    throw too_large("is " + std::to_string(bytes) + " bytes, over the limit of " +
                    std::to_string(limits.max_bytes));
  }
  std::string head(64, '\0');
  {
    std::ifstream in(path, std::ios::binary);
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<size_t>(in.gcount()));
  }
  if (sniff_video_type(head) == VideoType::kUnknown) {
    throw invalid("is not a video (expected MP4, MOV or WebM)");
  }

  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) throw Error(ErrorCode::kInternal, "video: pipe failed");
  const pid_t child = ::fork();
  if (child < 0) {
    ::close(fds[0]);
    ::close(fds[1]);
    throw Error(ErrorCode::kInternal, "video: fork failed");
  }
  if (child == 0) {
    ::close(fds[0]);
    decode_in_child(path, limits, options, fds[1]);
  }
  ::close(fds[1]);
  const auto deadline =
      std::chrono::steady_clock::now() +
      std::chrono::milliseconds(static_cast<int64_t>(options.timeout_seconds * 1000));
  Video video;
  std::string failure;
  ErrorCode failure_code = ErrorCode::kInvalidVideo;
  StreamInfo info{};
  if (!read_all(fds[0], &info, sizeof info, deadline)) {
    failure = "could not be decoded (the decoder stopped or overran its time)";
  }
  while (failure.empty()) {
    FrameHeader header{};
    if (!read_all(fds[0], &header, sizeof header, deadline)) {
      failure = "could not be decoded (the decoder stopped or overran its time)";
      break;
    }
    if (header.width == 0) {
      if (header.height == kEndUnopened) failure = "could not be opened as a video";
      if (header.height == kEndDamaged) failure = "could not be decoded (a damaged frame)";
      if (header.height == kEndTooManyPixels) {
        failure = "has frames over " + std::to_string(limits.max_pixels) + " pixels";
        failure_code = ErrorCode::kVideoTooLarge;
      }
      if (header.height == kEndTooManyFrames) {
        failure = "has over " + std::to_string(limits.max_frames) + " frames";
        failure_code = ErrorCode::kVideoTooLarge;
      }
      if (header.height == kEndTooLong) {
        failure = "lasts over " + std::to_string(limits.max_seconds) + " s";
        failure_code = ErrorCode::kVideoTooLarge;
      }
      break;
    }
    if (header.width < 0 || header.height <= 0 || header.width > options.max_side ||
        header.height > options.max_side) {
      failure = "could not be decoded (bad frame from the decoder)";
      break;
    }
    cv::Mat frame(header.height, header.width, CV_8UC3);
    if (!read_all(fds[0], frame.data, frame.total() * 3, deadline)) {
      failure = "could not be decoded (the decoder stopped or overran its time)";
      break;
    }
    video.frames.push_back(std::move(frame));
  }
  ::close(fds[0]);
  ::kill(child, SIGKILL);  // a no-op once it has exited
  int status = 0;
  while (::waitpid(child, &status, 0) < 0 && errno == EINTR) {
  }
  if (!failure.empty()) {
    video.frames.clear();
    throw Error(failure_code, label + " " + failure);
  }
  if (video.frames.empty()) throw invalid("has no decodable frame");
  video.fps = std::isfinite(info.fps) && info.fps >= 1 && info.fps <= 240 ? info.fps : 25.0;
  video.width = info.width;
  video.height = info.height;
  return video;
}

}  // namespace p3d::core
