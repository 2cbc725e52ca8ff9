#include "pipeline/evaluation/reenactment_evaluation.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/correlation.h"
#include "pipeline/core/video_io.h"
#include "pipeline/reenactment/driving_track.h"
#include "proto/error.h"

namespace p3d::evaluation {
namespace {

using nlohmann::json;

struct Series {
  std::map<int, double> mouth, eyes, yaw;  // by frame
};

Series measure(const std::vector<cv::Mat>& frames, double fps) {
  core::Video video;
  video.fps = fps;
  video.frames = frames;
  const reenactment::DrivingTrack track = reenactment::track_driving_video(video);
  Series s;
  for (const reenactment::TrackedFrame& f : track.tracked) {
    s.mouth[f.index] = reenactment::mouth_opening(f.shape);
    s.eyes[f.index] = reenactment::eye_opening(f.shape);
    s.yaw[f.index] = f.pose.yaw_deg;
  }
  return s;
}

core::Video read_clip(const std::filesystem::path& path) {
  core::VideoDecodeOptions options;
  options.max_side = 2048;  // the halves at their encoded size
  VideoLimits limits;
  limits.max_frames = 100000;
  limits.max_seconds = 3600;
  limits.max_bytes = int64_t{1} << 32;
  return core::read_video_file(path, path.string(), limits, options);
}

}  // namespace

json compare_faces(const std::vector<cv::Mat>& left, const std::vector<cv::Mat>& right, double fps,
                   bool mirrored) {
  const Series a = measure(left, fps), b = measure(right, fps);
  std::vector<double> mouth_a, mouth_b, eyes_a, eyes_b, yaw_error;
  double yaw_signed = 0;
  json series = json::array();  // per frame, so a miss can be looked at (plotted) frame by frame
  for (const auto& [frame, mouth] : a.mouth) {
    if (!b.mouth.count(frame)) continue;
    const double yaw_b = (mirrored ? -1 : 1) * b.yaw.at(frame);
    mouth_a.push_back(mouth);
    mouth_b.push_back(b.mouth.at(frame));
    eyes_a.push_back(a.eyes.at(frame));
    eyes_b.push_back(b.eyes.at(frame));
    yaw_error.push_back(std::abs(a.yaw.at(frame) - yaw_b));
    yaw_signed += yaw_b - a.yaw.at(frame);
    series.push_back({{"frame", frame},
                      {"mouth", {mouth, b.mouth.at(frame)}},
                      {"eyes", {a.eyes.at(frame), b.eyes.at(frame)}},
                      {"yaw_deg", {a.yaw.at(frame), yaw_b}}});
  }
  if (yaw_error.empty()) {
    throw Error(ErrorCode::kNoFace, "reenactment evaluation: no frame with a face on both sides");
  }
  std::vector<double> sorted = yaw_error;
  std::sort(sorted.begin(), sorted.end());
  return {{"frames", left.size()},
          {"frames_compared", yaw_error.size()},
          {"mouth_r", core::pearson(mouth_a, mouth_b)},
          {"eyes_r", core::pearson(eyes_a, eyes_b)},
          {"yaw_mean_abs_error_deg",
           std::accumulate(yaw_error.begin(), yaw_error.end(), 0.0) / yaw_error.size()},
          {"yaw_p95_abs_error_deg", sorted[static_cast<size_t>(0.95 * (sorted.size() - 1))]},
          {"yaw_mean_signed_error_deg", yaw_signed / yaw_error.size()},  // right minus left
          {"mouth_range",
           {*std::min_element(mouth_a.begin(), mouth_a.end()),
            *std::max_element(mouth_a.begin(), mouth_a.end())}},
          {"series", series}};
}

json evaluate_reenactment_clip(const std::filesystem::path& clip) {
  const core::Video video = read_clip(clip);
  std::vector<cv::Mat> left, right;
  for (const cv::Mat& frame : video.frames) {
    const int side = frame.rows;
    if (frame.cols <= side) {
      throw Error(ErrorCode::kInvalidVideo, clip.string() + " is not a side-by-side clip");
    }
    left.push_back(frame(cv::Rect(0, 0, frame.cols - side, side)).clone());
    right.push_back(frame(cv::Rect(frame.cols - side, 0, side, side)).clone());
  }
  json out = compare_faces(left, right, video.fps);
  out["clip"] = clip.string();
  return out;
}

json evaluate_mirror_ceiling(const std::filesystem::path& path) {
  const core::Video video = read_clip(path);
  std::vector<cv::Mat> mirrored;
  for (const cv::Mat& frame : video.frames) {
    cv::Mat m;
    cv::flip(frame, m, 1);
    mirrored.push_back(m);
  }
  json out = compare_faces(video.frames, mirrored, video.fps, true);
  out["video"] = path.string();
  return out;
}

}  // namespace p3d::evaluation
