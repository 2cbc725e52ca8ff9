#include "pipeline/texture/texture_optimizer.h"

#include <chrono>
#include <random>
#include <string>

#include "pipeline/texture/identity_term.h"
#include "pipeline/texture/strotss.h"
#include "proto/error.h"

namespace p3d::texture {

namespace F = torch::nn::functional;

namespace {

torch::Tensor upsample(const torch::Tensor& x, int64_t size) {
  return F::interpolate(x, F::InterpolateFuncOptions()
                               .size(std::vector<int64_t>{size, size})
                               .mode(torch::kBilinear)
                               .align_corners(false));
}

double seconds_between(std::chrono::steady_clock::time_point a,
                       std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Hypercolumn layers of one image: RGB rescaled to [-1, 1] (as the reference's images are)
// followed by the network's layers.
std::vector<torch::Tensor> hypercolumn_maps(const FeatureNet& net, const torch::Tensor& image) {
  std::vector<torch::Tensor> maps = net.features(image);
  maps.insert(maps.begin(), image * 2.0 - 1.0);
  return maps;
}

}  // namespace

std::vector<torch::Tensor> build_pyramid(const torch::Tensor& image, int levels) {
  std::vector<torch::Tensor> out;
  torch::Tensor current = image;
  for (int l = 0; l + 1 < levels; ++l) {
    const torch::Tensor down = F::avg_pool2d(current, F::AvgPool2dFuncOptions(2));
    out.push_back(current - upsample(down, current.size(2)));
    current = down;
  }
  out.push_back(current);
  return out;
}

torch::Tensor reconstruct_pyramid(const std::vector<torch::Tensor>& levels) {
  torch::Tensor x = levels.back();
  for (size_t l = levels.size() - 1; l-- > 0;) x = upsample(x, levels[l].size(2)) + levels[l];
  return x;
}

torch::Tensor optimize_texture(const torch::Tensor& content_texture,
                               const std::vector<ViewSampler>& views, const StyleReference& style,
                               const FeatureNet& net, const OptimizerSettings& s,
                               const IterationFn& progress, const std::atomic<bool>* cancel,
                               OptimizeTimings* timings, const SnapshotFn& snapshot) {
  const int64_t size = content_texture.size(-1);
  if (content_texture.dim() != 4 || content_texture.size(1) != 3 ||
      content_texture.size(2) != size || s.pyramid_levels < 1 ||
      size % (int64_t{1} << (s.pyramid_levels - 1)) != 0) {
    throw Error(ErrorCode::kInvalidArgument,
                "texture: the content texture must be square with a side divisible by 2^" +
                    std::to_string(s.pyramid_levels - 1));
  }
  if (views.empty()) throw Error(ErrorCode::kInvalidArgument, "texture: no views to optimise");
  if (s.iterations < 1 || s.samples < 2 || s.style_samples < 2 || s.resample_every < 1 ||
      s.detail_levels < 0 || s.detail_levels >= s.pyramid_levels || s.snapshot_every < 0 ||
      s.identity.every < 1 || s.identity.weight < 0) {
    throw Error(ErrorCode::kInvalidArgument, "texture: bad optimiser settings");
  }
  for (const size_t v : s.identity.views) {
    if (v >= views.size()) throw Error(ErrorCode::kInvalidArgument, "texture: bad identity view");
  }
  const GuideTerm& guide = s.guide;
  if (guide.active() && (guide.targets.size() != views.size() ||
                         guide.masks.size() != views.size() || guide.weight < 0)) {
    throw Error(ErrorCode::kInvalidArgument, "texture: a guide target and mask for every view");
  }
  std::mt19937_64 rng(s.seed);
  const torch::Tensor background = torch::full({3}, 0.5f);

  // Style hypercolumns, once per job.
  StyleTarget style_target;
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor locations = draw_random_locations(style.mask, s.style_samples, rng);
    if (locations.size(0) < 2) {
      throw Error(ErrorCode::kInvalidArgument, "texture: the style face region is empty");
    }
    style_target = make_style_target(sample_hypercolumns(
        hypercolumn_maps(net, style.image), locations, style.image.size(2), style.image.size(3)));
  }
  // Pixels the mesh covers fully in each view: only they are sampled, so the background never
  // enters the loss directly.
  std::vector<torch::Tensor> inside;
  for (const ViewSampler& v : views) {
    inside.push_back(v.coverage[0][0] > 0.999f);
    if (inside.back().sum().item<int64_t>() < 2) {
      throw Error(ErrorCode::kInvalidArgument, "texture: a view does not show the mesh");
    }
  }

  // The finest detail_levels levels are not optimised, so the texture is U(coarse) + detail:
  // `coarse` the content downsampled by 2^detail_levels, optimised as a Laplacian pyramid of its
  // own; U its bilinear upsampling to full size; `detail` the constant rest, so that iteration 0
  // shows the content exactly. A view looks both up separately (the lookup of an upsampled
  // image is the lookup of the image, up to the kinks between its texels), and the detail's
  // lookup is made once per view: no iteration touches a full-size texture, whose upsampling,
  // lookup and gradients were a quarter of an iteration at the default preset.
  torch::Tensor coarse_content = content_texture.detach();
  for (int l = 0; l < s.detail_levels; ++l) {
    coarse_content = F::avg_pool2d(coarse_content, F::AvgPool2dFuncOptions(2));
  }
  const torch::Tensor detail = content_texture.detach() - upsample(coarse_content, size);
  const std::vector<torch::Tensor> levels =
      build_pyramid(coarse_content, s.pyramid_levels - s.detail_levels);
  for (const torch::Tensor& l : levels) l.requires_grad_(true);
  torch::optim::Adam optimizer(levels, torch::optim::AdamOptions(s.learning_rate));
  const auto full_texture = [&] {
    torch::NoGradGuard no_grad;
    return (upsample(reconstruct_pyramid(levels), size) + detail).clamp(0.0, 1.0);
  };
  std::vector<torch::Tensor> detail_lookups(views.size());
  const auto take_snapshot = [&](int iteration) {
    if (snapshot) snapshot(iteration, full_texture());
  };
  if (s.snapshot_every > 0) take_snapshot(0);

  // The content views never change: their feature maps are kept while they fit the budget
  // (a third of an iteration's work), else recomputed.
  constexpr int64_t kContentCacheBytes = int64_t{256} << 20;
  int64_t cached_bytes = 0;
  std::vector<std::vector<torch::Tensor>> content_cache(views.size());
  auto content_maps = [&](size_t v) {
    if (!content_cache[v].empty()) return content_cache[v];
    std::vector<torch::Tensor> maps =
        hypercolumn_maps(net, render_view(content_texture, views[v], background));
    int64_t bytes = 0;
    for (const torch::Tensor& m : maps) bytes += m.numel() * static_cast<int64_t>(m.element_size());
    if (cached_bytes + bytes <= kContentCacheBytes) {
      cached_bytes += bytes;
      content_cache[v] = maps;
    }
    return maps;
  };

  // The identity term's targets: each of its views' descriptor with the content texture.
  const IdentityGuide& identity = s.identity;
  std::vector<torch::Tensor> identity_targets(views.size());
  if (identity.active()) {
    torch::NoGradGuard no_grad;
    for (const size_t v : identity.views) {
      identity_targets[v] =
          identity_descriptor(*identity.net, render_view(content_texture, views[v], background));
    }
  }

  // The guide's hypercolumn maps per view, made once (its targets never change either).
  std::vector<std::vector<torch::Tensor>> guide_maps(views.size());
  if (guide.active()) {
    torch::NoGradGuard no_grad;
    for (size_t v = 0; v < views.size(); ++v) {
      if (guide.targets[v].defined()) guide_maps[v] = hypercolumn_maps(net, guide.targets[v]);
    }
  }

  std::uniform_int_distribution<size_t> pick(0, views.size() - 1);
  std::uniform_int_distribution<size_t> pick_identity(
      0, identity.views.empty() ? 0 : identity.views.size() - 1);
  std::vector<torch::Tensor> locations(views.size());
  for (int it = 0; it < s.iterations; ++it) {
    if (cancel && cancel->load()) throw Error(ErrorCode::kCanceled, "texture: canceled");
    // The frontal view (first) opens the run; afterwards views are drawn at random, from the
    // identity term's views on its iterations.
    const bool with_identity = identity.active() && it % identity.every == 0;
    const size_t v = it == 0 ? 0 : with_identity ? identity.views[pick_identity(rng)] : pick(rng);
    const ViewSampler& view = views[v];
    if (it % s.resample_every == 0) {
      for (auto& l : locations) l = torch::Tensor();
    }
    if (!locations[v].defined()) locations[v] = draw_locations(inside[v], s.samples, rng);
    const torch::Tensor& where = locations[v];
    const int64_t h = view.height(), w = view.width();

    torch::Tensor content_columns;
    {
      torch::NoGradGuard no_grad;
      content_columns = sample_hypercolumns(content_maps(v), where, h, w);
    }
    using Clock = std::chrono::steady_clock;
    const Clock::time_point t0 = Clock::now();
    optimizer.zero_grad();
    if (!detail_lookups[v].defined()) {
      torch::NoGradGuard no_grad;
      detail_lookups[v] = lookup(detail, view);
    }
    const torch::Tensor stylized =
        composite(lookup(reconstruct_pyramid(levels), view) + detail_lookups[v], view, background);
    const Clock::time_point t1 = Clock::now();
    const std::vector<torch::Tensor> maps = hypercolumn_maps(net, stylized);
    const Clock::time_point t2 = Clock::now();
    const torch::Tensor output_columns = sample_hypercolumns(maps, where, h, w);
    const StrotssTerms loss = strotss_loss(output_columns, content_columns, style_target,
                                           s.content_weight, s.style_weight, s.precision);
    torch::Tensor total = loss.total;
    const Clock::time_point t3 = Clock::now();
    if (with_identity && identity_targets[v].defined()) {
      total = total + identity.weight * identity_loss(*identity.net, stylized, identity_targets[v]);
    }
    if (!guide_maps[v].empty()) {
      torch::Tensor guide_columns, weights;
      {
        torch::NoGradGuard no_grad;
        guide_columns = sample_hypercolumns(guide_maps[v], where, h, w);
        const torch::Tensor pixel = where.round().to(torch::kLong);
        weights = guide.masks[v].index({pixel.select(1, 1), pixel.select(1, 0)});
      }
      const torch::Tensor denominator = weights.sum() * output_columns.size(1);
      if (denominator.item<double>() > 0) {
        const torch::Tensor squared = (output_columns - guide_columns).pow(2).sum(1);
        total = total + guide.weight * (weights * squared).sum() / denominator;
      }
    }
    const Clock::time_point t3b = Clock::now();
    total.backward();
    const Clock::time_point t4 = Clock::now();
    optimizer.step();
    if (timings) {
      timings->render += seconds_between(t0, t1);
      timings->features += seconds_between(t1, t2);
      timings->loss += seconds_between(t2, t3);
      timings->identity += seconds_between(t3, t3b);
      timings->backward += seconds_between(t3b, t4);
      timings->step += seconds_between(t4, Clock::now());
    }
    if (progress) progress(it + 1, s.iterations);
    if (s.snapshot_every > 0 && ((it + 1) % s.snapshot_every == 0 || it + 1 == s.iterations)) {
      take_snapshot(it + 1);
    }
  }
  return full_texture();
}

}  // namespace p3d::texture
