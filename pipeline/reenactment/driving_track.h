#pragma once
// The face of a driving video, frame by frame: the 468-point mesh tracked from frame to frame
// as MediaPipe's tracker does (the next crop from the previous mesh; BlazeFace again where the
// face was lost), the head pose of each, and the mesh with the pose taken out. Torch-free.

#include <atomic>
#include <functional>
#include <vector>

#include "pipeline/core/video_io.h"
#include "pipeline/face/head_pose.h"

namespace p3d::reenactment {

struct TrackedFrame {
  int index = 0;        // frame of the video
  face::HeadPose pose;  // of the face in that frame
  face::Mesh468 shape;  // the mesh frontalised, centred and in canonical centimetres
  face::Mesh468 mesh;   // the mesh as tracked, in the frame's pixels
};

struct DrivingTrack {
  double fps = 25;
  int frames = 0;                     // in the video
  std::vector<TrackedFrame> tracked;  // frames with a face, in order
  int redetections = 0;               // frames where tracking was lost and BlazeFace ran again
};

using TrackProgressFn = std::function<void(int done, int total)>;

// Tracks the largest face. Throws p3d::Error(kNoFace) when no frame has one, kCanceled once
// `cancel` is set.
DrivingTrack track_driving_video(const core::Video& video, const TrackProgressFn& progress = {},
                                 const std::atomic<bool>* cancel = nullptr);

// Face-mesh measures the reenactment is checked by, in units of the outer eye-corner distance
// (points 33 and 263): mouth opening (13 to 14) and eye opening (159 to 145 and 386 to 374,
// averaged).
double mouth_opening(const face::Mesh468& mesh);
double eye_opening(const face::Mesh468& mesh);

}  // namespace p3d::reenactment
