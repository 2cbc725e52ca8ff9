#include "pipeline/texture/strotss.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "proto/error.h"

namespace p3d::texture {

namespace F = torch::nn::functional;

namespace {

torch::Tensor masked_pixels(const torch::Tensor& mask) {
  if (mask.dim() != 2) throw Error(ErrorCode::kInternal, "locations: mask must be [H, W]");
  return mask.to(torch::kBool).nonzero().flip(1).to(torch::kFloat32);  // (x, y) rows
}

torch::Tensor shuffled_head(const torch::Tensor& rows, int64_t count, std::mt19937_64& rng) {
  std::vector<int64_t> order(rows.size(0));
  for (size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int64_t>(i);
  std::shuffle(order.begin(), order.end(), rng);
  order.resize(std::min<size_t>(order.size(), static_cast<size_t>(count)));
  return rows.index_select(0, torch::tensor(order, torch::kInt64));
}

// a b, in `precision` (float32 out either way).
torch::Tensor product(const torch::Tensor& a, const torch::Tensor& b, Precision precision) {
  if (precision == Precision::kFloat32) return a.mm(b);
  return a.to(torch::kBFloat16).mm(b.to(torch::kBFloat16)).to(torch::kFloat32);
}

torch::Tensor unit_rows(const torch::Tensor& x) {
  return x / x.norm(2, 1, true).clamp_min(1e-8);
}

// The reference's "YUV": an orthonormal rotation putting luminance on the first axis.
torch::Tensor decorrelate_rgb(const torch::Tensor& rgb) {
  const torch::Tensor c = torch::tensor({{0.577350f, 0.577350f, 0.577350f},
                                         {-0.577350f, 0.788675f, -0.211325f},
                                         {-0.577350f, -0.211325f, 0.788675f}});
  return rgb.mm(c.t());
}

}  // namespace

Precision parse_precision(const std::string& name) {
  if (name == "float32") return Precision::kFloat32;
  if (name == "bfloat16") return Precision::kBFloat16;
  if (name == "auto") {
    return __builtin_cpu_supports("avx512bf16") ? Precision::kBFloat16 : Precision::kFloat32;
  }
  throw Error(ErrorCode::kInvalidArgument,
              "precision: '" + name + "' is not one of auto, float32, bfloat16");
}

Precision resolve_precision(const std::string& name) {
  if (!name.empty()) return parse_precision(name);
  const char* env = std::getenv("PORTRAIT3D_TEXTURE_PRECISION");
  return parse_precision(env && *env ? env : "auto");
}

const char* precision_name(Precision precision) {
  return precision == Precision::kBFloat16 ? "bfloat16" : "float32";
}

torch::Tensor draw_locations(const torch::Tensor& mask, int64_t count, std::mt19937_64& rng) {
  const torch::Tensor all = masked_pixels(mask);
  const int64_t stride = std::max<int64_t>(
      1,
      static_cast<int64_t>(std::floor(std::sqrt(
          static_cast<double>(all.size(0)) / static_cast<double>(std::max<int64_t>(count, 1))))));
  std::uniform_int_distribution<int64_t> offset(0, stride - 1);
  const int64_t ox = offset(rng), oy = offset(rng);
  const torch::Tensor xy = all.to(torch::kInt64);
  const torch::Tensor on_grid = ((xy.select(1, 0) - ox).remainder(stride) == 0) &
                                ((xy.select(1, 1) - oy).remainder(stride) == 0);
  return shuffled_head(all.index({on_grid}), count, rng);
}

torch::Tensor draw_random_locations(const torch::Tensor& mask, int64_t count,
                                    std::mt19937_64& rng) {
  return shuffled_head(masked_pixels(mask), count, rng);
}

torch::Tensor sample_hypercolumns(const std::vector<torch::Tensor>& maps,
                                  const torch::Tensor& locations, int64_t height, int64_t width) {
  // Pixel centres in grid_sample's normalised coordinates; align_corners=false makes the same
  // normalised point fall on the matching position of every coarser map.
  const torch::Tensor x = (locations.select(1, 0) + 0.5) * (2.0 / width) - 1.0;
  const torch::Tensor y = (locations.select(1, 1) + 0.5) * (2.0 / height) - 1.0;
  const torch::Tensor grid = torch::stack({x, y}, 1).view({1, 1, -1, 2});
  std::vector<torch::Tensor> columns;
  columns.reserve(maps.size());
  for (const torch::Tensor& map : maps) {
    const torch::Tensor s = F::grid_sample(map, grid,
                                           F::GridSampleFuncOptions()
                                               .mode(torch::kBilinear)
                                               .padding_mode(torch::kBorder)
                                               .align_corners(false));
    columns.push_back(s.view({s.size(1), -1}).t());  // [N, C_l]
  }
  return torch::cat(columns, 1);
}

torch::Tensor cosine_distance(const torch::Tensor& x, const torch::Tensor& y, Precision precision) {
  return 1.0 - product(unit_rows(x), unit_rows(y).t(), precision);
}

torch::Tensor euclidean_distance(const torch::Tensor& x, const torch::Tensor& y) {
  const torch::Tensor sq =
      x.pow(2).sum(1, true) + y.pow(2).sum(1).view({1, -1}) - 2.0 * x.mm(y.t());
  return (sq.clamp(1e-5, 1e5) / static_cast<double>(x.size(1))).sqrt();
}

torch::Tensor relaxed_emd(const torch::Tensor& cost) {
  return torch::max(std::get<0>(cost.min(1)).mean(), std::get<0>(cost.min(0)).mean());
}

torch::Tensor style_term(const torch::Tensor& x, const torch::Tensor& y, Precision precision) {
  return relaxed_emd(cosine_distance(x, y, precision));
}

namespace {

torch::Tensor covariance(const torch::Tensor& x, const torch::Tensor& mean,
                         Precision precision = Precision::kFloat32) {
  const torch::Tensor c = x - mean;
  return product(c.t(), c, precision) / static_cast<double>(x.size(0) - 1);
}

torch::Tensor moment_to(const torch::Tensor& x, const torch::Tensor& mean_y,
                        const torch::Tensor& cov_y, Precision precision) {
  const torch::Tensor mean_x = x.mean(0, true);
  return (mean_x - mean_y).abs().mean() + (covariance(x, mean_x, precision) - cov_y).abs().mean();
}

torch::Tensor palette_to(const torch::Tensor& x, const torch::Tensor& palette_y) {
  const torch::Tensor xd = decorrelate_rgb(x.narrow(1, 0, 3));
  return relaxed_emd(cosine_distance(xd, palette_y) + euclidean_distance(xd, palette_y));
}

}  // namespace

torch::Tensor moment_term(const torch::Tensor& x, const torch::Tensor& y, Precision precision) {
  const torch::Tensor mean_y = y.mean(0, true);
  return moment_to(x, mean_y, covariance(y, mean_y), precision);
}

torch::Tensor palette_term(const torch::Tensor& x, const torch::Tensor& y) {
  return palette_to(x, decorrelate_rgb(y.narrow(1, 0, 3)));
}

torch::Tensor content_term(const torch::Tensor& x, const torch::Tensor& y, Precision precision) {
  torch::Tensor mx = cosine_distance(x, x, precision);
  mx = mx / mx.sum(0, true);
  torch::Tensor my = cosine_distance(y, y, precision);
  my = my / my.sum(0, true);
  return (mx - my).abs().mean() * static_cast<double>(x.size(0));
}

StyleTarget make_style_target(const torch::Tensor& style) {
  if (style.dim() != 2 || style.size(0) < 2 || style.size(1) < 3) {
    throw Error(ErrorCode::kInternal, "make_style_target: need [M >= 2, C >= 3] hypercolumns");
  }
  torch::NoGradGuard no_grad;
  StyleTarget t;
  t.columns = style;
  t.unit = unit_rows(style);
  t.mean = style.mean(0, true);
  t.covariance = covariance(style, t.mean);
  t.palette = decorrelate_rgb(style.narrow(1, 0, 3));
  return t;
}

StrotssTerms strotss_loss(const torch::Tensor& output, const torch::Tensor& content,
                          const StyleTarget& style, double content_weight, double style_weight,
                          Precision precision) {
  if (output.dim() != 2 || output.sizes() != content.sizes() ||
      style.columns.size(1) != output.size(1) || output.size(1) < 3 || output.size(0) < 2) {
    throw Error(ErrorCode::kInternal, "strotss_loss: mismatched hypercolumn sets");
  }
  StrotssTerms t;
  t.content = content_term(output, content, precision);
  t.style = relaxed_emd(1.0 - product(unit_rows(output), style.unit.t(), precision));
  t.moment = moment_to(output, style.mean, style.covariance, precision);
  t.palette = palette_to(output, style.palette);
  const double palette_weight = 1.0 / std::max(content_weight, 1.0);
  t.total = (content_weight * t.content +
             style_weight * (t.style + t.moment + palette_weight * t.palette)) /
            (content_weight + 2.0);
  return t;
}

}  // namespace p3d::texture
