#pragma once
// `portrait3d eval-reenactment`: does the stylized head follow the driving video? Both halves of
// a reenactment clip (driving frame left, stylized head right: reenactment_clip.h) are tracked
// as any video is, and per frame the mouth opening and eye opening (driving_track.h) and the
// head's yaw are compared: Pearson r of each opening, and the yaw's mean absolute difference
// (and its signed mean, right minus left: a constant offset shows there). `series` lists the
// frames' values, left and right.
// The measure's own ceiling: a video beside its mirror image. Torch-free interface.

#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

namespace p3d::evaluation {

// Tracks both sequences and compares them frame by frame. `mirrored`: the right side is the
// left's mirror image, so its yaw is compared negated.
nlohmann::json compare_faces(const std::vector<cv::Mat>& left, const std::vector<cv::Mat>& right,
                             double fps, bool mirrored = false);

// A clip of write_reenactment_clip: the head is the right-most height x height square.
nlohmann::json evaluate_reenactment_clip(const std::filesystem::path& clip);

// The ceiling: `video` beside its own mirror image.
nlohmann::json evaluate_mirror_ceiling(const std::filesystem::path& video);

}  // namespace p3d::evaluation
