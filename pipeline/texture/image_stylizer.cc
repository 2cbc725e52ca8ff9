#include "pipeline/texture/image_stylizer.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/timing.h"
#include "pipeline/texture/feature_net.h"
#include "pipeline/texture/texture_lookup.h"
#include "pipeline/texture/texture_optimizer.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

// The margin around the picture, a share of its long side.
constexpr double kMarginFraction = 0.05;

void require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, message);
}

cv::Size fit_long_side(cv::Size size, int long_side) {
  const double s = static_cast<double>(long_side) / std::max(size.width, size.height);
  return {std::max(1, static_cast<int>(std::lround(size.width * s))),
          std::max(1, static_cast<int>(std::lround(size.height * s)))};
}

cv::Mat resized(const cv::Mat& image, cv::Size size) {
  if (image.size() == size) return image;
  cv::Mat out;
  cv::resize(image, out, size, 0, 0, cv::INTER_AREA);
  return out;
}

torch::Tensor mask_tensor(const cv::Mat& mask) {
  cv::Mat m = mask.isContinuous() ? mask : mask.clone();
  return torch::from_blob(m.data, {m.rows, m.cols}, torch::kFloat32).clone().clamp(0.0, 1.0);
}

}  // namespace

void ImageStyleOptions::Check() const {
  require(iterations >= 1 && iterations <= 5000, "portrait iterations: must be in [1, 5000]");
  require(view_size >= 64 && view_size <= 1024, "portrait view_size: must be in [64, 1024]");
  require(samples >= 16 && samples <= 16384, "portrait samples: must be in [16, 16384]");
  require(style_samples >= 16 && style_samples <= 65536,
          "portrait style_samples: must be in [16, 65536]");
  require(resample_every >= 1, "portrait resample_every: must be at least 1");
  require(style_weight >= 0 && style_weight <= 10, "style_weight: must be in [0, 10]");
  require(content_weight >= 0 && content_weight <= 10, "content_weight: must be in [0, 10]");
  require(guide_weight >= 0 && guide_weight <= 10, "portrait_guide_weight: must be in [0, 10]");
  require(learning_rate > 0 && learning_rate <= 1, "portrait learning_rate: must be in (0, 1]");
  if (!precision.empty()) parse_precision(precision);
}

ImageStyleResult stylize_image(const cv::Mat& content, const cv::Mat& style, const cv::Mat& guide,
                               const cv::Mat& guide_mask, const ImageStyleOptions& options,
                               const TextureProgressFn& progress, const std::atomic<bool>* cancel) {
  options.Check();
  require(!content.empty() && content.type() == CV_8UC3, "portrait: expected an 8-bit BGR photo");
  require(!style.empty() && style.type() == CV_8UC3, "portrait: expected an 8-bit BGR artwork");
  const bool guided = !guide.empty() && options.guide_weight > 0;
  if (guided) {
    require(guide.type() == CV_8UC3 && guide.size() == content.size(),
            "portrait: the guide must be 8-bit BGR of the photo's size");
    require(guide_mask.type() == CV_32FC1 && guide_mask.size() == content.size(),
            "portrait: the guide mask must be CV_32F of the photo's size");
  }
  ImageStyleResult result;
  result.feature_net = resolve_feature_net(options.feature_net);
  const std::shared_ptr<const FeatureNet> net = shared_feature_net(result.feature_net);

  OptimizerSettings s = optimizer_settings(options);
  // The picture on a square canvas (the optimiser's pyramid is square), its side a multiple of
  // the coarsest level's stride, mirrored around it by a margin that the view sees too: the
  // optimisation painted bands along the picture's edges when they were the view's edges.
  const int stride = 1 << (s.pyramid_levels - 1);
  const int width = content.cols, height = content.rows;
  const int margin = static_cast<int>(std::lround(kMarginFraction * std::max(width, height)));
  const int region_w = width + 2 * margin, region_h = height + 2 * margin;
  const int side =
      std::max(2 * stride, (std::max(region_w, region_h) + stride - 1) / stride * stride);
  const auto on_canvas = [&](const cv::Mat& image, int border) {
    cv::Mat out;
    cv::copyMakeBorder(image, out, margin, side - height - margin, margin, side - width - margin,
                       border, cv::Scalar::all(0));
    return out;
  };
  const cv::Mat canvas = on_canvas(content, cv::BORDER_REFLECT_101);

  // One view: the picture and its margin at view_size (long side), every pixel inside.
  const cv::Size region(region_w, region_h);
  const cv::Size view = fit_long_side(region, std::min(options.view_size, std::max(width, height)));
  cv::Mat uv(view, CV_32FC2);
  for (int y = 0; y < view.height; ++y) {
    for (int x = 0; x < view.width; ++x) {
      uv.at<cv::Vec2f>(y, x) = {static_cast<float>((x + 0.5) * region_w / view.width / side),
                                static_cast<float>((y + 0.5) * region_h / view.height / side)};
    }
  }
  const std::vector<ViewSampler> views = {
      make_view_sampler(uv, cv::Mat(view, CV_32FC1, cv::Scalar(1)))};
  // The view of a picture of the content's size (the guide and its mask).
  const auto in_view = [&](const cv::Mat& image, int border) {
    return resized(on_canvas(image, border)(cv::Rect(0, 0, region_w, region_h)), view);
  };

  // The style is the whole artwork, at the view's scale.
  const cv::Mat style_view = resized(style, fit_long_side(style.size(), options.view_size));
  StyleReference reference;
  reference.image = bgr_to_tensor(style_view);
  reference.mask = torch::ones({style_view.rows, style_view.cols}, torch::kBool);

  result.precision = precision_name(s.precision);
  // Detail finer than the view resolves is the content's own (as in the texture stage).
  result.detail_levels = std::clamp(
      static_cast<int>(std::lround(std::log2(std::max(1.0, texels_per_pixel(views[0], side))))), 0,
      s.pyramid_levels - 2);
  s.detail_levels = result.detail_levels;
  if (guided) {
    s.guide.weight = options.guide_weight;
    s.guide.targets = {bgr_to_tensor(in_view(guide, cv::BORDER_REFLECT_101))};
    s.guide.masks = {mask_tensor(in_view(guide_mask, cv::BORDER_CONSTANT))};
  }

  const auto start = std::chrono::steady_clock::now();
  const torch::Tensor stylized =
      optimize_texture(bgr_to_tensor(canvas), views, reference, *net, s, progress, cancel);
  result.optimize_seconds = core::seconds_since(start);
  result.image = rgb_tensor_to_bgr(stylized)(cv::Rect(margin, margin, width, height)).clone();
  return result;
}

}  // namespace p3d::texture
