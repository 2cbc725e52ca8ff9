// Each STROTSS term against a slow loop implementation written here from the reference's
// formulas (double precision), plus hand-worked values for the small pieces.

#include "pipeline/texture/strotss.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>
#include <vector>

#include "proto/error.h"

namespace p3d::texture {
namespace {

using Rows = std::vector<std::vector<double>>;

Rows to_rows(const torch::Tensor& t) {
  const torch::Tensor d = t.to(torch::kFloat64).contiguous();
  Rows rows(d.size(0), std::vector<double>(d.size(1)));
  const auto a = d.accessor<double, 2>();
  for (size_t i = 0; i < rows.size(); ++i)
    for (size_t j = 0; j < rows[i].size(); ++j) rows[i][j] = a[i][j];
  return rows;
}

double dot(const std::vector<double>& a, const std::vector<double>& b) {
  double s = 0;
  for (size_t k = 0; k < a.size(); ++k) s += a[k] * b[k];
  return s;
}

double cos_dist(const std::vector<double>& a, const std::vector<double>& b) {
  return 1.0 - dot(a, b) / std::sqrt(dot(a, a)) / std::sqrt(dot(b, b));
}

double emd_loop(const Rows& cost) {
  double rows = 0, cols = 0;
  for (const auto& r : cost) rows += *std::min_element(r.begin(), r.end());
  for (size_t j = 0; j < cost[0].size(); ++j) {
    double m = 1e300;
    for (const auto& r : cost) m = std::min(m, r[j]);
    cols += m;
  }
  return std::max(rows / cost.size(), cols / cost[0].size());
}

double style_loop(const Rows& x, const Rows& y) {
  Rows c(x.size(), std::vector<double>(y.size()));
  for (size_t i = 0; i < x.size(); ++i)
    for (size_t j = 0; j < y.size(); ++j) c[i][j] = cos_dist(x[i], y[j]);
  return emd_loop(c);
}

double moment_loop(const Rows& x, const Rows& y) {
  const size_t d = x[0].size();
  auto mean = [&](const Rows& r) {
    std::vector<double> m(d, 0.0);
    for (const auto& v : r)
      for (size_t k = 0; k < d; ++k) m[k] += v[k] / r.size();
    return m;
  };
  auto cov = [&](const Rows& r, const std::vector<double>& m, size_t a, size_t b) {
    double s = 0;
    for (const auto& v : r) s += (v[a] - m[a]) * (v[b] - m[b]);
    return s / (r.size() - 1);
  };
  const auto mx = mean(x), my = mean(y);
  double mu = 0, sigma = 0;
  for (size_t k = 0; k < d; ++k) mu += std::abs(mx[k] - my[k]) / d;
  for (size_t a = 0; a < d; ++a)
    for (size_t b = 0; b < d; ++b) sigma += std::abs(cov(x, mx, a, b) - cov(y, my, a, b)) / (d * d);
  return mu + sigma;
}

double palette_loop(const Rows& x, const Rows& y) {
  // Rows of the reference's rgb_to_yuv matrix.
  const double c[3][3] = {{0.577350, 0.577350, 0.577350},
                          {-0.577350, 0.788675, -0.211325},
                          {-0.577350, -0.211325, 0.788675}};
  auto yuv = [&](const std::vector<double>& v) {
    std::vector<double> o(3, 0.0);
    for (int r = 0; r < 3; ++r)
      for (int k = 0; k < 3; ++k) o[r] += c[r][k] * v[k];
    return o;
  };
  Rows cost(x.size(), std::vector<double>(y.size()));
  for (size_t i = 0; i < x.size(); ++i) {
    for (size_t j = 0; j < y.size(); ++j) {
      const auto a = yuv(x[i]), b = yuv(y[j]);
      double sq = 0;
      for (int k = 0; k < 3; ++k) sq += (a[k] - b[k]) * (a[k] - b[k]);
      cost[i][j] = cos_dist(a, b) + std::sqrt(std::clamp(sq, 1e-5, 1e5) / 3.0);
    }
  }
  return emd_loop(cost);
}

double content_loop(const Rows& x, const Rows& y) {
  const size_t n = x.size();
  auto normalised = [&](const Rows& r) {
    Rows m(n, std::vector<double>(n));
    for (size_t j = 0; j < n; ++j) {
      double col = 0;
      for (size_t i = 0; i < n; ++i) col += (m[i][j] = cos_dist(r[i], r[j]));
      for (size_t i = 0; i < n; ++i) m[i][j] /= col;
    }
    return m;
  };
  const Rows mx = normalised(x), my = normalised(y);
  double s = 0;
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j) s += std::abs(mx[i][j] - my[i][j]);
  return s / (n * n) * n;
}

class StrotssTerms : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(11);
    out_ = torch::randn({7, 5});
    content_ = torch::randn({7, 5});
    style_ = torch::randn({9, 5});
  }
  torch::Tensor out_, content_, style_;
};

TEST(RelaxedEmd, HandWorkedMatrix) {
  // Row minima 0.1, 0.2 (mean 0.15); column minima 0.1, 0.2, 0.3 (mean 0.2): the max is 0.2.
  const torch::Tensor cost = torch::tensor({0.1f, 0.5f, 0.3f, 0.4f, 0.2f, 0.9f}).view({2, 3});
  EXPECT_NEAR(relaxed_emd(cost).item<double>(), 0.2, 1e-6);
  EXPECT_NEAR(relaxed_emd(cost.t()).item<double>(), 0.2, 1e-6);
}

TEST(CosineDistance, HandWorkedVectors) {
  const torch::Tensor x = torch::tensor({1.f, 0.f, 1.f, 1.f}).view({2, 2});
  const torch::Tensor y = torch::tensor({0.f, 2.f, -3.f, 0.f}).view({2, 2});
  const torch::Tensor d = cosine_distance(x, y);
  EXPECT_NEAR(d[0][0].item<double>(), 1.0, 1e-6);                   // orthogonal
  EXPECT_NEAR(d[0][1].item<double>(), 2.0, 1e-6);                   // opposite
  EXPECT_NEAR(d[1][0].item<double>(), 1.0 - std::sqrt(0.5), 1e-6);  // 45 degrees
  EXPECT_NEAR(d[1][1].item<double>(), 1.0 + std::sqrt(0.5), 1e-6);  // 135 degrees
}

TEST_F(StrotssTerms, StyleMatchesLoop) {
  EXPECT_NEAR(style_term(out_, style_).item<double>(), style_loop(to_rows(out_), to_rows(style_)),
              1e-5);
}

TEST_F(StrotssTerms, MomentMatchesLoop) {
  EXPECT_NEAR(moment_term(out_, style_).item<double>(), moment_loop(to_rows(out_), to_rows(style_)),
              1e-5);
  EXPECT_NEAR(moment_term(style_, style_).item<double>(), 0.0, 1e-6);
}

TEST_F(StrotssTerms, PaletteMatchesLoopAndUsesOnlyRgb) {
  const double expected =
      palette_loop(to_rows(out_.narrow(1, 0, 3)), to_rows(style_.narrow(1, 0, 3)));
  EXPECT_NEAR(palette_term(out_, style_).item<double>(), expected, 1e-5);
  torch::Tensor changed = out_.clone();
  changed.narrow(1, 3, 2).fill_(42.0f);
  EXPECT_NEAR(palette_term(changed, style_).item<double>(), expected, 1e-5);
}

TEST_F(StrotssTerms, ContentMatchesLoopAndIgnoresScale) {
  EXPECT_NEAR(content_term(out_, content_).item<double>(),
              content_loop(to_rows(out_), to_rows(content_)), 1e-5);
  // Self-similarity is unchanged when every feature vector is rescaled.
  EXPECT_NEAR(content_term(out_ * 3.0, out_).item<double>(), 0.0, 1e-5);
}

TEST_F(StrotssTerms, TotalWeighsTheTerms) {
  for (double cw : {0.5, 4.0}) {
    const auto t = strotss_loss(out_, content_, make_style_target(style_), cw, 1.5);
    const double expected =
        (cw * content_loop(to_rows(out_), to_rows(content_)) +
         1.5 * (style_loop(to_rows(out_), to_rows(style_)) +
                moment_loop(to_rows(out_), to_rows(style_)) +
                palette_loop(to_rows(out_.narrow(1, 0, 3)), to_rows(style_.narrow(1, 0, 3))) /
                    std::max(cw, 1.0))) /
        (cw + 2.0);
    EXPECT_NEAR(t.total.item<double>(), expected, 1e-4) << "content weight " << cw;
  }
}

TEST(Precision, BFloat16ProductsKeepEveryTermWithinAPercentOfFloat32) {
  // Hypercolumn-like sets (non-negative, a thousand channels) as the texture stage has them.
  torch::manual_seed(3);
  const torch::Tensor out = torch::randn({256, 1024}).relu();
  const torch::Tensor content = torch::randn({256, 1024}).relu();
  const StyleTarget style = make_style_target(torch::randn({512, 1024}).relu());
  const auto f32 = strotss_loss(out, content, style, 2.0, 2.0, Precision::kFloat32);
  const auto bf16 = strotss_loss(out, content, style, 2.0, 2.0, Precision::kBFloat16);
  for (const auto& [name, a, b] :
       {std::tuple{"content", f32.content, bf16.content},
        std::tuple{"style", f32.style, bf16.style}, std::tuple{"moment", f32.moment, bf16.moment},
        std::tuple{"total", f32.total, bf16.total}}) {
    EXPECT_NEAR(b.item<double>(), a.item<double>(), 0.01 * std::abs(a.item<double>())) << name;
    EXPECT_NE(b.item<double>(), a.item<double>()) << name << ": not computed in bfloat16";
  }
  // Gradients point the same way.
  const torch::Tensor x32 = out.clone().requires_grad_(true),
                      x16 = out.clone().requires_grad_(true);
  strotss_loss(x32, content, style, 2.0, 2.0, Precision::kFloat32).total.backward();
  strotss_loss(x16, content, style, 2.0, 2.0, Precision::kBFloat16).total.backward();
  const double cosine = (x32.grad() * x16.grad()).sum().item<double>() /
                        (x32.grad().norm() * x16.grad().norm()).item<double>();
  EXPECT_GT(cosine, 0.99);
}

TEST(Precision, NamesParseAndAutoFollowsTheCpu) {
  EXPECT_EQ(parse_precision("float32"), Precision::kFloat32);
  EXPECT_EQ(parse_precision("bfloat16"), Precision::kBFloat16);
  EXPECT_EQ(parse_precision("auto"),
            __builtin_cpu_supports("avx512bf16") ? Precision::kBFloat16 : Precision::kFloat32);
  EXPECT_STREQ(precision_name(Precision::kBFloat16), "bfloat16");
  EXPECT_THROW(parse_precision("fp16"), Error);
}

TEST(Hypercolumns, BilinearAtPixelCentresOfEveryLayer) {
  // A 4x4 image (one channel = x + 4y) and a 2x2 layer [[0, 1], [2, 3]].
  const torch::Tensor image = torch::arange(16, torch::kFloat32).view({1, 1, 4, 4});
  const torch::Tensor layer = torch::tensor({0.f, 1.f, 2.f, 3.f}).view({1, 1, 2, 2});
  const torch::Tensor loc = torch::tensor({1.f, 1.f, 3.f, 0.f, 2.f, 1.f}).view({3, 2});
  const torch::Tensor h = sample_hypercolumns({image, layer}, loc, 4, 4);
  ASSERT_EQ(h.sizes(), (std::vector<int64_t>{3, 2}));
  EXPECT_NEAR(h[0][0].item<double>(), 5.0, 1e-5);  // pixel (1, 1) of the image itself
  EXPECT_NEAR(h[1][0].item<double>(), 3.0, 1e-5);
  EXPECT_NEAR(h[2][0].item<double>(), 6.0, 1e-5);
  // Pixel (1, 1) lies at (0.25, 0.25) of the layer's texel grid: 0.1875 + 0.375 + 0.1875.
  EXPECT_NEAR(h[0][1].item<double>(), 0.75, 1e-5);
  // Pixel (3, 0) at (1.25, -0.25), clamped to the border: column 1, row 0 = 1.
  EXPECT_NEAR(h[1][1].item<double>(), 1.0, 1e-5);
  // Pixel (2, 1) at (0.75, 0.25): 0.75 * 0.75 * 1 + 0.25 * 0.25 * 2 + 0.75 * 0.25 * 3 ...
  EXPECT_NEAR(h[2][1].item<double>(), 0.75 * 0.75 * 1 + 0.25 * 0.25 * 2 + 0.75 * 0.25 * 3, 1e-5);
}

TEST(Locations, StridedGridInsideTheMaskAndSeeded) {
  torch::Tensor mask = torch::zeros({64, 64}, torch::kBool);
  mask.slice(0, 8, 56).slice(1, 4, 60).fill_(true);
  std::mt19937_64 rng(5);
  const torch::Tensor a = draw_locations(mask, 100, rng);
  ASSERT_EQ(a.size(0), 100);
  const torch::Tensor ai = a.to(torch::kInt64);
  const auto p = ai.accessor<int64_t, 2>();
  std::set<std::pair<int64_t, int64_t>> seen;
  // 48 * 56 masked pixels for 100 samples: stride floor(sqrt(26.88)) = 5.
  const int64_t rx = p[0][0] % 5, ry = p[0][1] % 5;
  for (int64_t i = 0; i < a.size(0); ++i) {
    EXPECT_TRUE(mask.index({p[i][1], p[i][0]}).item<bool>());
    EXPECT_EQ(p[i][0] % 5, rx);
    EXPECT_EQ(p[i][1] % 5, ry);
    seen.insert({p[i][0], p[i][1]});
  }
  EXPECT_EQ(seen.size(), 100u);
  std::mt19937_64 again(5);
  EXPECT_TRUE(torch::equal(draw_locations(mask, 100, again), a));
  // A mask smaller than the request gives all its pixels.
  torch::Tensor tiny = torch::zeros({8, 8}, torch::kBool);
  tiny[2][3] = true;
  tiny[5][1] = true;
  EXPECT_EQ(draw_random_locations(tiny, 10, rng).size(0), 2);
  EXPECT_EQ(draw_locations(tiny, 10, rng).size(0), 2);
}

TEST(Locations, GradientsFlowThroughSampledLayers) {
  torch::Tensor layer = torch::rand({1, 2, 3, 3}).requires_grad_(true);
  const torch::Tensor loc = torch::tensor({2.f, 3.f}).view({1, 2});
  sample_hypercolumns({layer}, loc, 6, 6).sum().backward();
  EXPECT_GT(layer.grad().abs().sum().item<double>(), 0.0);
}

}  // namespace
}  // namespace p3d::texture
