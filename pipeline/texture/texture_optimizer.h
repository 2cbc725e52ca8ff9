#pragma once
// Multi-view texture optimisation (the paper's stage 2): the texture, parameterised as a
// Laplacian pyramid, is optimised with Adam so that its renders through a bank of fixed
// views match the style image under the STROTSS loss while keeping the self-similarity of the
// same views rendered with the content texture.

#include <torch/torch.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

#include "pipeline/texture/feature_net.h"
#include "pipeline/texture/strotss.h"
#include "pipeline/texture/texture_lookup.h"
#include "pipeline/texture/texture_stage.h"

namespace p3d::texture {

// The identity term (identity_term.h) as the optimiser applies it: every `every`-th iteration
// draws its view from `views` (indices into the view bank) and adds weight * (1 - cos) of the
// stylized view's faceres descriptor against the content view's. Off without a network or
// views, or at weight 0.
struct IdentityGuide {
  const FeatureNet* net = nullptr;
  std::vector<size_t> views;
  double weight = 0;
  int every = 1;
  bool active() const { return net && !views.empty() && weight > 0; }
};

// A perceptual guide (paper section 6.4, geometry-aware image style transfer): in a view that
// has a target, the stylized view's hypercolumns at the sampled locations are pulled towards
// the target's, weighted by the mask there: weight * sum m_i |o_i - g_i|^2 / (C sum m_i).
struct GuideTerm {
  std::vector<torch::Tensor> targets;  // per view: [1, 3, H, W] RGB in [0, 1], or undefined
  std::vector<torch::Tensor> masks;    // per view: [H, W] float in [0, 1]
  double weight = 0;
  bool active() const { return weight > 0 && !targets.empty(); }
};

// What the user's weights 1.0 mean to the loss. STROTSS scales its content weight by 16 at its
// first scale and halves it per scale, 4 at its third (256 px, our views' size); at 4 and style
// 1 the three dev pairs of `portrait3d bench` kept the photo's look (style distance 0.32-0.47
// at the default preset, centernet). Content 2 and style 2 took it to 0.20-0.33 with identity
// 0.64-0.84 (was 0.65-0.85); content 1 and style 4 gained no style and lost identity (0.51 on
// Obama x Picasso).
constexpr double kContentScale = 2.0;
constexpr double kStyleScale = 2.0;

struct OptimizerSettings {
  int iterations = 200;
  // Adam, on texture values in [0, 1]. Not the paper's RMSprop: its square average starts at
  // zero, so its first steps are 10x the rate on every texel a gradient reaches, speckle that
  // later iterations do not undo (README, "Presets, speed and quality").
  double learning_rate = 0.01;
  int pyramid_levels = 6;    // Laplacian levels; the coarsest is texture_size / 2^(levels-1)
  int samples = 1024;        // output locations per iteration
  int style_samples = 5000;  // style hypercolumns, drawn once
  int resample_every = 10;   // iterations between redraws of the output locations
  // The finest `detail_levels` pyramid levels are not optimised: they keep the content
  // texture's detail. Levels finer than the views resolve get only weak, noisy gradients, and
  // Adam moves every value a full step whatever its gradient's size: per-texel colour grain.
  int detail_levels = 0;
  int snapshot_every = 0;       // iterations between snapshots (0 = none)
  double content_weight = 1.0;  // cw of the STROTSS total
  double style_weight = 1.0;
  Precision precision = Precision::kFloat32;  // the loss's matrix products (strotss.h)
  IdentityGuide identity;
  GuideTerm guide;
  uint64_t seed = 0;
};

// The settings a stage's user options give (TextureStageOptions and ImageStyleOptions name
// these fields alike): counts, rate and seed as they are, the weights at the loss's scale,
// the precision resolved (resolve_precision).
template <typename Options>
OptimizerSettings optimizer_settings(const Options& o) {
  OptimizerSettings s;
  s.iterations = o.iterations;
  s.learning_rate = o.learning_rate;
  s.samples = o.samples;
  s.style_samples = o.style_samples;
  s.resample_every = o.resample_every;
  s.content_weight = kContentScale * o.content_weight;
  s.style_weight = kStyleScale * o.style_weight;
  s.precision = resolve_precision(o.precision);
  s.seed = o.seed;
  return s;
}

// Style reference: image [1, 3, H, W] RGB in [0, 1] and the [H, W] bool mask of its face.
struct StyleReference {
  torch::Tensor image;
  torch::Tensor mask;
};

// Called once per iteration with (iteration done, total).
using IterationFn = std::function<void(int, int)>;
// Called with the texture ([1, 3, T, T] RGB, clamped to [0, 1], no gradient) before the first
// iteration (0), after every `snapshot_every` iterations and after the last.
using SnapshotFn = std::function<void(int iteration, const torch::Tensor& texture)>;

// Laplacian pyramid of `image` ([1, 3, T, T]): levels[0] finest detail ... levels.back() the
// coarsest image; reconstruct_pyramid(build_pyramid(x)) == x.
std::vector<torch::Tensor> build_pyramid(const torch::Tensor& image, int levels);
torch::Tensor reconstruct_pyramid(const std::vector<torch::Tensor>& levels);

// content_texture: [1, 3, T, T] RGB in [0, 1] (T divisible by 2^(levels-1)). Returns the
// stylized texture, clamped to [0, 1]. Throws p3d::Error(kCanceled) as soon as `cancel` is set
// (checked every iteration), p3d::Error(kInvalidArgument) on unusable inputs.
torch::Tensor optimize_texture(const torch::Tensor& content_texture,
                               const std::vector<ViewSampler>& views, const StyleReference& style,
                               const FeatureNet& net, const OptimizerSettings& settings,
                               const IterationFn& progress, const std::atomic<bool>* cancel,
                               OptimizeTimings* timings = nullptr, const SnapshotFn& snapshot = {});

}  // namespace p3d::texture
