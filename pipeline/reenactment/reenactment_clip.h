#pragma once
// The clip people compare a reenactment by: every driving frame on the left and the stylized
// head rendered with that frame's expression and head pose on the right, at the same height.
// WebM (VP8) through OpenCV's FFmpeg backend: Chromium plays it. Torch-free.

#include <filesystem>
#include <string>

#include <opencv2/core.hpp>

#include "pipeline/core/video_io.h"
#include "pipeline/reenactment/motion.h"
#include "pipeline/reenactment/mouth_interior.h"

namespace p3d::reenactment {

// The right half of frame `frame` of the clip: `height` pixels square, on white, the mouth's
// inside drawn as mouth_interior.h says (`texture` is paint_mouth_interior's). Video frames
// without a face show the last tracked frame's expression and pose. Drawn at kSupersampling
// times the side and averaged down: the texture is four times finer than a 256 px head, and
// sampled once per pixel its strokes aliased into grain that changed from frame to frame.
constexpr int kSupersampling = 2;
cv::Mat render_frame(const Rig& rig, const cv::Mat& texture, const Motion& motion, int frame,
                     int height);

// Encodes the clip into `path` (a .webm file) and returns its width; the head is the right-most
// `height` x `height` square, drawn as render_frame draws it, with `interior` (the job's own,
// add_mouth_interior(rig.mesh), made once for the model and the clip). Throws
// p3d::Error(kInternal) when the encoder is unavailable.
int write_reenactment_clip(const Rig& rig, const MouthInterior& interior, const cv::Mat& texture,
                           const Motion& motion, const core::Video& video,
                           const std::filesystem::path& path, int height = 256);

}  // namespace p3d::reenactment
