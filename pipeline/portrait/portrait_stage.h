#pragma once
// The whole portrait as a picture (paper section 6.4, geometry-aware image style transfer):
// the photo warped as the face's shape changed (photo_warp.h), the stylized head rendered into
// it at the photo's pose, and whole-image STROTSS (texture/image_stylizer.h) with that render
// as the guide of the face region, so hair, clothes and background take the style with the
// face and the face keeps the artwork's shape. Torch-free.

#include <atomic>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/portrait/photo_warp.h"
#include "pipeline/render/mesh.h"
#include "pipeline/texture/image_stylizer.h"
#include "proto/job.h"

namespace p3d::portrait {

struct PortraitOptions {
  int max_side = 1024;  // the picture's long side at most (the photo's when smaller)
  // false: the plain 2D STROTSS baseline of `portrait3d eval` (no warp, no head, no guide).
  bool geometry = true;
  texture::ImageStyleOptions style;
  // Throws p3d::Error(kInvalidArgument) naming the first bad field.
  void Check() const;
};

// The options a job runs with: its preset's counts, the job's style and content weights,
// portrait_guide_weight and seed; feature_net and precision as the texture stage's.
PortraitOptions job_portrait_options(const JobParams& params, const std::string& feature_net,
                                     const std::string& precision);

struct PortraitResult {
  cv::Mat image;  // CV_8UC3 BGR: the portrait (portrait.png)
  // The optimisation's start and guide: the warped photo with the stylized head drawn in.
  cv::Mat start;
  cv::Mat face_mask;  // CV_32F in [0, 1]: where the guide counts
  cv::Mat photo;      // the photo at the portrait's size, before the warp
  // The drawn head's depth (CV_32F, +inf off the head) and coverage (CV_32F): the bust's face.
  cv::Mat face_depth, face_coverage;
  double scale = 1;              // portrait pixels per photo pixel
  render::Mesh face_mesh;        // the face in the portrait's pixels (the stylized mesh)
  Landmarks68 target_landmarks;  // the translated landmarks in the portrait's pixels
  PhotoWarp warp;  // its image is released; its map (the bust carries the matte by it) stays
  texture::ImageStyleResult style;
  double warp_seconds = 0, render_seconds = 0;
};

// photo, style: 8-bit BGR; geo: the job's geometry; texture: the stylized texture of geo.mesh.
// Throws p3d::Error (kInvalidArgument, kCanceled).
PortraitResult run_portrait(const cv::Mat& photo, const cv::Mat& style,
                            const geometry::GeometryResult& geo, const cv::Mat& texture,
                            const PortraitOptions& options,
                            const texture::TextureProgressFn& progress,
                            const std::atomic<bool>* cancel);

// The record of result.json and eval: size, warp, optimisation and seconds.
nlohmann::json portrait_summary(const PortraitResult& result, const PortraitOptions& options);

// What a portrait is scored by: the faceres identity of its face (framed by `face_mesh` as the
// photo's face is framed by the photo's mesh), the style of the whole picture, and the 68
// landmarks found on it against the translated ones (NME over the outer eye corners; unset,
// with the reason, when no face is found).
struct PortraitDescriptors {
  std::vector<float> identity, style;
  std::optional<double> landmark_nme;
  std::string landmark_error;
};
PortraitDescriptors describe_portrait(const cv::Mat& image, const render::Mesh& face_mesh,
                                      const Landmarks68& target_landmarks);

}  // namespace p3d::portrait
