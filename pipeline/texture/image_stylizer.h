#pragma once
// Whole-image STROTSS (Kolkin et al. 2019) with the texture stage's loss and optimiser, behind a
// torch-free interface: the picture itself is the "texture", seen through one view of it, and
// the style is the whole artwork. An optional guide pulls a region towards a target picture by
// a perceptual term (paper section 6.4: the stylized head rendered into the photo guides the
// face region, so the whole picture is stylized consistently and the face keeps the 3D
// result's shape and paint).

#include <atomic>
#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "pipeline/texture/texture_stage.h"

namespace p3d::texture {

struct ImageStyleOptions {
  int iterations = 100;
  int view_size = 256;  // long side of the view optimised (the picture's aspect ratio)
  int samples = 1024;   // output locations per iteration
  int style_samples = 2048;
  int resample_every = 10;
  double style_weight = 1.0;    // user scale, as TextureStageOptions
  double content_weight = 1.0;  // user scale, as TextureStageOptions
  double guide_weight = 0.25;   // the guide term's weight (0 = off), the job's default
  double learning_rate = 0.01;
  uint64_t seed = 0;
  std::string feature_net;  // as TextureStageOptions
  std::string precision;    // as TextureStageOptions
  // Throws p3d::Error(kInvalidArgument) naming the first bad field.
  void Check() const;
};

struct ImageStyleResult {
  cv::Mat image;  // CV_8UC3 BGR, the content's size
  std::string feature_net;
  std::string precision;
  int detail_levels = 0;  // finest pyramid levels kept from the content (texture_optimizer.h)
  double optimize_seconds = 0;
};

// content, style: 8-bit BGR; guide: empty, or 8-bit BGR of the content's size with guide_mask
// CV_32F in [0, 1] (where the guide counts). Throws p3d::Error (kInvalidArgument for bad input,
// kCanceled once `cancel` is set).
ImageStyleResult stylize_image(const cv::Mat& content, const cv::Mat& style, const cv::Mat& guide,
                               const cv::Mat& guide_mask, const ImageStyleOptions& options,
                               const TextureProgressFn& progress, const std::atomic<bool>* cancel);

}  // namespace p3d::texture
