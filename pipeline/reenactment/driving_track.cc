#include "pipeline/reenactment/driving_track.h"

#include <cmath>

#include "proto/error.h"

namespace p3d::reenactment {
namespace {

// Below this face flag the tracked mesh no longer sits on a face.
constexpr double kLostFace = 0.5;

double distance(const face::Point3& a, const face::Point3& b) {
  return std::hypot(a[0] - b[0], a[1] - b[1]);
}

face::Mesh468 canonical_shape(const face::Mesh468& mesh, const face::HeadPose& pose) {
  face::Mesh468 shape = face::frontalize(mesh, pose);
  for (face::Point3& p : shape) {
    for (int k = 0; k < 3; ++k) p[k] = (p[k] - pose.centre[k]) / pose.scale;
  }
  return shape;
}

}  // namespace

double mouth_opening(const face::Mesh468& m) {
  return distance(m[13], m[14]) / distance(m[33], m[263]);
}

double eye_opening(const face::Mesh468& m) {
  return 0.5 * (distance(m[159], m[145]) + distance(m[386], m[374])) / distance(m[33], m[263]);
}

DrivingTrack track_driving_video(const core::Video& video, const TrackProgressFn& progress,
                                 const std::atomic<bool>* cancel) {
  const auto analyzer = face::FaceAnalyzer::shared();
  DrivingTrack track;
  track.fps = video.fps;
  track.frames = static_cast<int>(video.frames.size());
  face::Mesh468 previous;
  for (int i = 0; i < track.frames; ++i) {
    if (cancel && cancel->load()) throw Error(ErrorCode::kCanceled, "reenactment canceled");
    const cv::Mat& frame = video.frames[i];
    face::Mesh468 mesh;
    if (!previous.empty()) {
      double confidence = 0;
      mesh = analyzer->track_mesh(frame, previous, &confidence);
      if (confidence < kLostFace) mesh.clear();
    }
    if (mesh.empty()) {
      try {
        face::FaceOptions options;
        options.label = "driving video frame " + std::to_string(i);
        options.method = face::Method::kBlazeface;
        mesh = analyzer->analyze(frame, options).face.mesh468;
        if (!previous.empty()) ++track.redetections;
      } catch (const Error& e) {
        if (e.code() != ErrorCode::kNoFace) throw;
      }
    }
    previous = mesh;
    if (progress) progress(i + 1, track.frames);
    if (mesh.empty()) continue;
    TrackedFrame tracked;
    tracked.index = i;
    tracked.pose = face::estimate_head_pose(mesh);
    tracked.shape = canonical_shape(mesh, tracked.pose);
    tracked.mesh = std::move(mesh);
    track.tracked.push_back(std::move(tracked));
  }
  if (track.tracked.empty()) {
    throw Error(ErrorCode::kNoFace, "no face found in any frame of the driving video");
  }
  return track;
}

}  // namespace p3d::reenactment
