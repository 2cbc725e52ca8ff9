#include "pipeline/texture/texture_stage.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <memory>
#include <random>

#include <spdlog/spdlog.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/timing.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "pipeline/texture/feature_net.h"
#include "pipeline/texture/identity_term.h"
#include "pipeline/texture/texture_optimizer.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

using Clock = std::chrono::steady_clock;
using core::seconds_since;

// The identity term: its loss weight at content 1, its views (near-frontal, where faceres
// reads faces best) and how often it runs (its forward and backward through faceres cost about
// an iteration's worth).
constexpr double kIdentityScale = 1.0;
constexpr double kIdentityMaxYaw = 15.0;
constexpr double kIdentityMaxPitch = 15.0;
constexpr int kIdentityEvery = 2;

void require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, message);
}

}  // namespace

StyleRegion style_face_region(const cv::Mat& image, const Landmarks68& points, int size) {
  require(points.size() == 68,
          "style landmarks: expected 68 points, got " + std::to_string(points.size()));
  std::vector<cv::Point2f> hull_points;
  float x0 = 1e30f, x1 = -1e30f, y0 = 1e30f, y1 = -1e30f;
  for (const auto& p : points) {
    require(std::isfinite(p[0]) && std::isfinite(p[1]), "style landmarks: not finite");
    hull_points.emplace_back(static_cast<float>(p[0]), static_cast<float>(p[1]));
    x0 = std::min(x0, hull_points.back().x);
    x1 = std::max(x1, hull_points.back().x);
    y0 = std::min(y0, hull_points.back().y);
    y1 = std::max(y1, hull_points.back().y);
  }
  require(x1 - x0 >= 8 && y1 - y0 >= 8, "style landmarks: the face is too small");
  const float lift = 0.3f * (y1 - y0);
  for (int i = 17; i <= 26; ++i)
    hull_points.emplace_back(hull_points[i].x, hull_points[i].y - lift);
  y0 -= lift;
  const float side = std::max(x1 - x0, y1 - y0) / 0.9f;
  const float scale = static_cast<float>(size) / side;
  const float cx = 0.5f * (x0 + x1), cy = 0.5f * (y0 + y1);
  const cv::Matx23f to_view(scale, 0, 0.5f * size - scale * cx, 0, scale, 0.5f * size - scale * cy);
  StyleRegion region;
  cv::warpAffine(image, region.image, to_view, cv::Size(size, size), cv::INTER_AREA,
                 cv::BORDER_REPLICATE);
  std::vector<cv::Point2f> hull;
  cv::convexHull(hull_points, hull);
  std::vector<cv::Point> poly;
  for (const auto& p : hull) {
    const cv::Point2f q(to_view(0, 0) * p.x + to_view(0, 2), to_view(1, 1) * p.y + to_view(1, 2));
    poly.emplace_back(cvRound(q.x), cvRound(q.y));
  }
  region.mask = cv::Mat::zeros(size, size, CV_8U);
  cv::fillConvexPoly(region.mask, poly, cv::Scalar(1));
  return region;
}

namespace {

// The style's face region as the optimiser takes it.
StyleReference style_reference(const cv::Mat& image, const Landmarks68& points, int size) {
  const StyleRegion region = style_face_region(image, points, size);
  StyleReference style;
  style.image = bgr_to_tensor(region.image);
  style.mask =
      torch::from_blob(region.mask.data, {size, size}, torch::kUInt8).clone().to(torch::kBool);
  return style;
}

}  // namespace

void TextureStageOptions::Check() const {
  require(iterations >= 1 && iterations <= 5000, "iterations: must be in [1, 5000]");
  require(view_size >= 64 && view_size <= 1024, "view_size: must be in [64, 1024]");
  require(texture_size >= 128 && texture_size <= 4096 && (texture_size & (texture_size - 1)) == 0,
          "texture_size: must be a power of two in [128, 4096]");
  require(view_count >= 1 && view_count <= 256, "view_count: must be in [1, 256]");
  require(style_weight >= 0 && style_weight <= 10, "style_weight: must be in [0, 10]");
  require(content_weight >= 0 && content_weight <= 10, "content_weight: must be in [0, 10]");
  require(identity_weight >= 0 && identity_weight <= 10, "identity_weight: must be in [0, 10]");
  require(learning_rate > 0 && learning_rate <= 1, "learning_rate: must be in (0, 1]");
  require(samples >= 16 && samples <= 16384, "samples: must be in [16, 16384]");
  require(style_samples >= 16 && style_samples <= 65536, "style_samples: must be in [16, 65536]");
  require(resample_every >= 1, "resample_every: must be at least 1");
  require(detail_levels >= -1 && detail_levels <= 4, "detail_levels: must be in [-1, 4]");
  require(snapshot_every >= 0, "snapshot_every: must be at least 0");
  if (!precision.empty()) parse_precision(precision);
}

nlohmann::json texture_options_json(const TextureStageOptions& o) {
  return {{"iterations", o.iterations},
          {"view_size", o.view_size},
          {"view_count", o.view_count},
          {"texture_size", o.texture_size},
          {"samples", o.samples},
          {"style_samples", o.style_samples},
          {"resample_every", o.resample_every},
          {"detail_levels", o.detail_levels},
          {"style_weight", o.style_weight},
          {"content_weight", o.content_weight},
          {"identity_weight", o.identity_weight},
          {"optimizer", "adam"},
          {"learning_rate", o.learning_rate},
          {"flat", o.flat}};
}

TextureStageOptions texture_preset(const std::string& name) {
  // The loss, not the network, is most of an iteration here (2 CPU cores): the reference's
  // 1024 output x 5000 style samples cost several times the network. fast and default sample
  // 512 x 1024; default's 120 iterations take about 11 s (portrait3d bench: 0.09 s an iteration
  // at 256 px, README "Presets, speed and quality"); high keeps the reference's counts.
  TextureStageOptions o;
  if (name == "fast") {
    o.iterations = 80;
    o.view_size = 192;
    o.texture_size = 512;
    o.view_count = 8;
    o.samples = 512;
    o.style_samples = 1024;
  } else if (name == "default") {
    o.iterations = 120;
    o.view_size = 256;
    o.texture_size = 1024;
    o.samples = 512;
    o.style_samples = 1024;
  } else if (name == "high") {
    o.iterations = 600;  // the paper's count
    o.view_size = 384;
    o.texture_size = 2048;
    o.view_count = 32;
  } else {
    throw Error(ErrorCode::kInvalidArgument,
                "preset: '" + name + "' is not one of fast, default, high");
  }
  return o;
}

TextureStageOptions job_texture_options(const JobParams& params, const std::string& feature_net) {
  TextureStageOptions options = texture_preset(params.preset);
  if (params.iterations) options.iterations = params.iterations;
  if (params.view_size) options.view_size = params.view_size;
  if (params.texture_size) options.texture_size = params.texture_size;
  options.style_weight = params.style_weight;
  options.content_weight = params.content_weight;
  options.seed = params.seed;
  options.feature_net = feature_net;
  options.Check();
  return options;
}

std::vector<ViewAngle> draw_view_angles(int count, uint64_t seed) {
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);
  std::uniform_real_distribution<double> yaw(-30.0, 30.0), pitch(-20.0, 20.0);
  std::vector<ViewAngle> views{{0.0, 0.0}};
  while (static_cast<int>(views.size()) < count) {
    const double y = yaw(rng);
    views.push_back({y, pitch(rng)});
  }
  return views;
}

std::string resolve_feature_net(const std::string& feature_net) {
  if (!feature_net.empty()) return feature_net;
  const char* vgg = std::getenv("PORTRAIT3D_VGG16");
  if (vgg && *vgg) return std::string("vgg16:") + vgg;
  return "centernet";
}

TextureStageResult run_texture_stage(const render::Mesh& mesh, const cv::Mat& content_texture,
                                     const cv::Mat& style_image, const Landmarks68& style_landmarks,
                                     const TextureStageOptions& options,
                                     const TextureProgressFn& progress,
                                     const std::atomic<bool>* cancel,
                                     const TextureSnapshotFn& snapshot) {
  options.Check();
  render::validate_mesh(mesh);
  require(!content_texture.empty() && content_texture.type() == CV_8UC3,
          "content texture: expected an 8-bit BGR image");
  require(!style_image.empty() && style_image.type() == CV_8UC3,
          "style image: expected an 8-bit BGR image");
  TextureStageResult result;
  result.feature_net = resolve_feature_net(options.feature_net);
  const std::shared_ptr<const FeatureNet> net = shared_feature_net(result.feature_net);
  const int t = options.texture_size;

  Clock::time_point start = Clock::now();
  render::RenderOptions render_options;
  render_options.texture_width = t;
  render_options.texture_height = t;
  std::vector<ViewSampler> views;
  std::vector<size_t> identity_views;  // none for the flat chart: it is not a picture of a face
  if (options.flat) {
    views.push_back(flat_view_sampler(mesh, options.view_size));
  } else {
    for (const ViewAngle& a : draw_view_angles(options.view_count, options.seed)) {
      if (std::abs(a.yaw_deg) <= kIdentityMaxYaw && std::abs(a.pitch_deg) <= kIdentityMaxPitch) {
        identity_views.push_back(views.size());
      }
      const render::Camera camera =
          render::orbit_camera(mesh, a.yaw_deg, a.pitch_deg, options.view_size, options.view_size);
      const render::RenderBuffers buffers = render::render(mesh, camera, render_options);
      cv::Mat uv;
      buffers.uv.convertTo(uv, CV_32FC2, 1.0 / t);  // texel units -> [0, 1]
      views.push_back(make_view_sampler(uv, buffers.coverage));
    }
  }
  result.view_seconds = seconds_since(start);

  start = Clock::now();
  const StyleReference style = style_reference(style_image, style_landmarks, options.view_size);
  result.style_seconds = seconds_since(start);

  cv::Mat content = content_texture;
  if (content.rows != t || content.cols != t) {
    cv::resize(content_texture, content, cv::Size(t, t), 0, 0, cv::INTER_AREA);
  }
  OptimizerSettings s = optimizer_settings(options);
  result.precision = precision_name(s.precision);
  std::shared_ptr<const FeatureNet> faceres;
  if (options.identity_weight > 0 && options.content_weight > 0 && !identity_views.empty()) {
    faceres = identity_network();
    s.identity.net = faceres.get();
    s.identity.views = identity_views;
    s.identity.weight = kIdentityScale * options.content_weight * options.identity_weight;
    s.identity.every = kIdentityEvery;
    result.identity_loss_weight = s.identity.weight;
    result.identity_views = static_cast<int>(identity_views.size());
    result.identity_every = kIdentityEvery;
  }
  result.texels_per_pixel = texels_per_pixel(views[0], t);
  result.detail_levels =
      options.detail_levels >= 0
          ? options.detail_levels
          : std::clamp(
                static_cast<int>(std::lround(std::log2(std::max(result.texels_per_pixel, 1.0)))), 0,
                s.pyramid_levels - 2);
  s.detail_levels = result.detail_levels;
  s.snapshot_every = snapshot ? options.snapshot_every : 0;
  SnapshotFn on_snapshot;
  if (snapshot) {
    on_snapshot = [&](int iteration, const torch::Tensor& texture) {
      snapshot(iteration, rgb_tensor_to_bgr(texture));
    };
  }
  start = Clock::now();
  const torch::Tensor stylized =
      optimize_texture(bgr_to_tensor(content), views, style, *net, s, progress, cancel,
                       &result.optimize_parts, on_snapshot);
  result.optimize_seconds = seconds_since(start);
  result.texture = rgb_tensor_to_bgr(stylized);
  spdlog::debug("texture: {} iterations with {} in {:.1f} s", options.iterations,
                result.feature_net, result.optimize_seconds);
  return result;
}

}  // namespace p3d::texture
