#pragma once
// The texture stage (paper stage 2) behind a torch-free interface: the deformed mesh, its
// canonical (photo) texture and the style artwork in, the stylized texture out. Views are
// rasterised once here (pipeline/render); the optimisation itself is texture_optimizer.h.

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"
#include "proto/job.h"

namespace p3d::texture {

struct TextureStageOptions {
  int iterations = 200;
  int view_size = 256;      // square views, pixels
  int texture_size = 1024;  // output texture side, a power of two
  int view_count = 16;      // views in the bank: the frontal one + random yaw/pitch
  // The 2D baseline: a single view that is the texture map itself (view_size square, the UV
  // chart the mesh uses as coverage) instead of the bank; view_count is then unused.
  bool flat = false;
  double style_weight = 1.0;  // user scale; the STROTSS weights are 2x these (texture_stage.cc)
  double content_weight = 1.0;
  // Scale of the identity term (identity_term.h), which content_weight also scales, as the
  // likeness control should; 0 = off (as before the term existed, for comparison).
  double identity_weight = 1.0;
  double learning_rate = 0.01;  // Adam (texture_optimizer.h)
  int samples = 1024;           // output locations per iteration
  int style_samples = 5000;
  int resample_every = 10;
  // Finest Laplacian levels that keep the photo's detail instead of being optimised; -1 = as
  // many as the frontal view does not resolve (round(log2 texels per view pixel)).
  int detail_levels = -1;
  int snapshot_every = 0;  // iterations between snapshots of the texture (0 = none)
  uint64_t seed = 0;
  // "" = the default: $PORTRAIT3D_VGG16 (path of torchvision's vgg16-397923af.pth) when set,
  // else "centernet". Also "vgg16:PATH", "vgg16-random", "facemesh", "blazeface", the ImageNet
  // "inception_v3" and "mobilenet_v2" (feature_net.h); a suffix "+softmax" adds the softmax
  // transform of Wang et al. 2021. centernet is the default by `portrait3d eval` on the 12 dev
  // pairs at the default preset: style top-1 0.917 and identity top-1 1.0 as inception_v3, with
  // style distance 0.238 against 0.318 and identity cosine 0.665 against 0.645; mobilenet_v2 and
  // every +softmax fell far behind (README, "The feature network").
  std::string feature_net;
  // Number format of the loss's matrix products (strotss.h): "auto", "float32" or "bfloat16";
  // "" = $PORTRAIT3D_TEXTURE_PRECISION when set, else "auto". auto (bfloat16 on this workplace's
  // CPUs) is the default by `portrait3d eval` and deploy/bench_speed.sh (README, "Presets, speed
  // and quality"); float32 is the earlier path, kept for comparison.
  std::string precision;

  // Throws p3d::Error(kInvalidArgument) naming the first bad field.
  void Check() const;
};

// The options as result files record them (every field but the seed, the network and the
// precision, which the records give resolved).
nlohmann::json texture_options_json(const TextureStageOptions& options);

// "fast", "default", "high"; throws p3d::Error(kInvalidArgument) for another name.
TextureStageOptions texture_preset(const std::string& name);

// The options a job runs with: its preset, overridden by the job's own iterations, view and
// texture size, weights and seed; feature_net as in TextureStageOptions. Checked.
TextureStageOptions job_texture_options(const JobParams& params, const std::string& feature_net);

struct ViewAngle {
  double yaw_deg = 0;
  double pitch_deg = 0;
};

// The frontal view, then count - 1 views with yaw uniform in [-30, 30] and pitch in [-20, 20].
std::vector<ViewAngle> draw_view_angles(int count, uint64_t seed);

// Where an optimisation's time went, summed over its iterations (seconds): the texture
// lookup of the view, the feature network's forward pass, the hypercolumns and the loss, the
// backward pass through all of them, and the Adam step.
// `identity` is the identity term's forward pass (its backward is in `backward`).
struct OptimizeTimings {
  double render = 0, features = 0, loss = 0, backward = 0, step = 0, identity = 0;
};

struct TextureStageResult {
  cv::Mat texture;              // CV_8UC3 BGR, texture_size square
  std::string feature_net;      // the network used, e.g. "centernet"
  std::string precision;        // the loss's products as run: "float32" or "bfloat16"
  int detail_levels = 0;        // as resolved from the options
  double texels_per_pixel = 0;  // of the frontal view (texture_lookup.h)
  // The identity term as run: its loss weight, its views in the bank, one iteration in `every`.
  double identity_loss_weight = 0;
  int identity_views = 0;
  int identity_every = 0;
  double view_seconds = 0;  // rasterising the view bank
  double style_seconds = 0;
  double optimize_seconds = 0;
  OptimizeTimings optimize_parts;
};

using TextureProgressFn = std::function<void(int iteration, int total)>;
// The texture as it is after `iteration` iterations (0 = the photo's), CV_8UC3 BGR.
using TextureSnapshotFn = std::function<void(int iteration, const cv::Mat& texture)>;

// mesh: the deformed mesh in the photo's frame with UVs; content_texture: its canonical
// texture, 8-bit BGR (resized to texture_size when needed); style_image: 8-bit BGR artwork;
// style_landmarks: its 68 points, which select the face region the style is taken from.
// `snapshot`, when set, is called as options.snapshot_every says (texture_optimizer.h).
// Throws p3d::Error (kInvalidArgument for bad input, kCanceled once `cancel` is set).
TextureStageResult run_texture_stage(const render::Mesh& mesh, const cv::Mat& content_texture,
                                     const cv::Mat& style_image, const Landmarks68& style_landmarks,
                                     const TextureStageOptions& options,
                                     const TextureProgressFn& progress,
                                     const std::atomic<bool>* cancel,
                                     const TextureSnapshotFn& snapshot = {});

// The style image's face, framed as the views frame the mesh (the face fills 0.9 of a `size`
// square), and its CV_8U mask (1 inside): the hull of the 68 landmarks with the brows lifted
// over the forehead the face mesh has. The texture stage takes its style from here.
struct StyleRegion {
  cv::Mat image;  // CV_8UC3 BGR, size x size
  cv::Mat mask;   // CV_8U, 0 or 1
};
StyleRegion style_face_region(const cv::Mat& image, const Landmarks68& landmarks, int size);

// The name `feature_net` resolves to ("" -> the default as above).
std::string resolve_feature_net(const std::string& feature_net);

}  // namespace p3d::texture
