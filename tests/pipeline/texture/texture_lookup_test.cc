#include "pipeline/texture/texture_lookup.h"

#include <gtest/gtest.h>

#include "proto/error.h"

namespace p3d::texture {
namespace {

// A 3x4 view whose pixels look at assorted points of a texture, half of them partly covered.
ViewSampler tiny_view() {
  cv::Mat uv(3, 4, CV_32FC2), coverage(3, 4, CV_32FC1);
  for (int y = 0; y < 3; ++y) {
    for (int x = 0; x < 4; ++x) {
      uv.at<cv::Vec2f>(y, x) = {0.07f + 0.23f * x, 0.11f + 0.29f * y};
      coverage.at<float>(y, x) = (x + y) % 2 ? 1.0f : 0.6f;
    }
  }
  return make_view_sampler(uv, coverage);
}

TEST(TextureLookup, TexelCentresReturnTexelsAndBackgroundFillsUncovered) {
  // 2x2 texture, one colour per texel; uv at the texel centres (0.25 / 0.75).
  const torch::Tensor texture =
      torch::tensor({0.f, 1.f, 2.f, 3.f, 10.f, 11.f, 12.f, 13.f, 20.f, 21.f, 22.f, 23.f})
          .view({1, 3, 2, 2});
  cv::Mat uv(1, 3, CV_32FC2), coverage(1, 3, CV_32FC1);
  uv.at<cv::Vec2f>(0, 0) = {0.75f, 0.25f};  // texel (row 0, col 1)
  uv.at<cv::Vec2f>(0, 1) = {0.25f, 0.75f};  // texel (row 1, col 0)
  uv.at<cv::Vec2f>(0, 2) = {0.5f, 0.5f};    // the middle: mean of all four
  coverage.at<float>(0, 0) = 1.0f;
  coverage.at<float>(0, 1) = 0.5f;
  coverage.at<float>(0, 2) = 1.0f;
  const torch::Tensor bg = torch::tensor({100.f, 200.f, 300.f});
  const torch::Tensor out = render_view(texture, make_view_sampler(uv, coverage), bg);
  ASSERT_EQ(out.sizes(), (std::vector<int64_t>{1, 3, 1, 3}));
  const auto a = out.accessor<float, 4>();
  EXPECT_NEAR(a[0][0][0][0], 1.0, 1e-5);
  EXPECT_NEAR(a[0][1][0][0], 11.0, 1e-5);
  EXPECT_NEAR(a[0][0][0][1], 0.5 * 2.0 + 0.5 * 100.0, 1e-4);
  EXPECT_NEAR(a[0][2][0][1], 0.5 * 22.0 + 0.5 * 300.0, 1e-4);
  EXPECT_NEAR(a[0][0][0][2], 1.5, 1e-5);
  EXPECT_NEAR(a[0][2][0][2], 21.5, 1e-5);
}

TEST(TextureLookup, GradientMatchesFiniteDifferences) {
  ViewSampler view = tiny_view();
  view.grid = view.grid.to(torch::kFloat64);
  view.coverage = view.coverage.to(torch::kFloat64);
  torch::manual_seed(3);
  const torch::Tensor texture = torch::rand({1, 3, 4, 4}, torch::kFloat64);
  const torch::Tensor bg = torch::tensor({0.2, 0.4, 0.6}, torch::kFloat64);
  const torch::Tensor weights = torch::rand({1, 3, 3, 4}, torch::kFloat64);
  auto loss = [&](const torch::Tensor& t) {
    return (render_view(t, view, bg).pow(2) * weights).sum();
  };
  torch::Tensor param = texture.clone().requires_grad_(true);
  loss(param).backward();
  const torch::Tensor grad = param.grad();
  const double eps = 1e-6;
  int nonzero = 0;
  for (int64_t i = 0; i < texture.numel(); ++i) {
    torch::Tensor plus = texture.clone(), minus = texture.clone();
    plus.view({-1})[i] += eps;
    minus.view({-1})[i] -= eps;
    const double fd = (loss(plus).item<double>() - loss(minus).item<double>()) / (2 * eps);
    EXPECT_NEAR(grad.view({-1})[i].item<double>(), fd, 1e-6) << "texel " << i;
    nonzero += std::abs(fd) > 1e-9;
  }
  EXPECT_GT(nonzero, 10);  // the view really looks at the texture
}

TEST(TextureLookup, RejectsBadBuffers) {
  EXPECT_THROW(make_view_sampler(cv::Mat(2, 2, CV_32FC1), cv::Mat(2, 2, CV_32FC1)), Error);
  EXPECT_THROW(make_view_sampler(cv::Mat(2, 2, CV_32FC2), cv::Mat(2, 3, CV_32FC1)), Error);
}

TEST(TextureLookup, FlatViewIsTheTextureMapOverTheUvChart) {
  // Two triangles over the left half of the UV square, the vertices anywhere in space: the
  // flat view ignores positions.
  render::Mesh mesh;
  mesh.vertices.resize(4, 3);
  mesh.vertices << 3, 1, 7, 40, 2, -5, 41, 30, 2, 2, 33, 0;
  mesh.faces.resize(2, 3);
  mesh.faces << 0, 1, 2, 0, 2, 3;
  mesh.uv.resize(4, 2);
  mesh.uv << 0, 0, 0.5, 0, 0.5, 1, 0, 1;
  const int size = 8;
  const ViewSampler view = flat_view_sampler(mesh, size);
  ASSERT_EQ(view.height(), size);
  ASSERT_EQ(view.width(), size);
  const auto grid = view.grid.accessor<float, 4>();
  const auto coverage = view.coverage.accessor<float, 4>();
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      // grid_sample's [-1, 1] of pixel centre (x + 0.5) / size: the identity.
      EXPECT_NEAR(grid[0][y][x][0], 2 * (x + 0.5) / size - 1, 1e-6);
      EXPECT_NEAR(grid[0][y][x][1], 2 * (y + 0.5) / size - 1, 1e-6);
      EXPECT_NEAR(coverage[0][0][y][x], x < size / 2 ? 1.0 : 0.0, 1e-6) << x << "," << y;
    }
  }
  // Rendering the view looks up each texel at its own place.
  const torch::Tensor texture = torch::rand({1, 3, size, size});
  const torch::Tensor out = render_view(texture, view, torch::zeros({3}));
  EXPECT_TRUE(torch::allclose(out.slice(3, 0, size / 2), texture.slice(3, 0, size / 2), 1e-5));
  EXPECT_EQ(out.slice(3, size / 2).abs().max().item<float>(), 0.0f);
}

TEST(TextureLookup, LookupOfAnUpsampledImageIsTheLookupOfTheImage) {
  // The optimiser looks the coarse part of the texture up directly instead of upsampling it
  // first (texture_optimizer.cc): the two agree up to the kinks between coarse texels, which
  // white noise has most of (measured: mean 2.4 % of its deviation, at most 0.13).
  torch::manual_seed(5);
  const torch::Tensor coarse = torch::rand({1, 3, 16, 16});
  const torch::Tensor fine =
      torch::nn::functional::interpolate(coarse, torch::nn::functional::InterpolateFuncOptions()
                                                     .size(std::vector<int64_t>{64, 64})
                                                     .mode(torch::kBilinear)
                                                     .align_corners(false));
  cv::Mat uv(40, 40, CV_32FC2), coverage(40, 40, CV_32F, cv::Scalar(1.0f));
  cv::RNG rng(7);
  rng.fill(uv, cv::RNG::UNIFORM, 0.05, 0.95);
  const ViewSampler view = make_view_sampler(uv, coverage);
  const torch::Tensor a = lookup(coarse, view), b = lookup(fine, view);
  EXPECT_LT((a - b).abs().mean().item<double>(), 0.035 * coarse.std().item<double>());
  EXPECT_LT((a - b).abs().max().item<double>(), 0.2);
  // Misaligned by half a coarse texel, the lookups would differ by far more.
  const torch::Tensor shifted = lookup(torch::roll(fine, {2}, {3}), view);
  EXPECT_GT((a - shifted).abs().mean().item<double>(), 0.1 * coarse.std().item<double>());
  // composite puts the background where the mesh is missing.
  const torch::Tensor bg = torch::tensor({0.25f, 0.5f, 0.75f});
  ViewSampler half = view;
  half.coverage = torch::zeros_like(view.coverage);
  EXPECT_LT((composite(a, half, bg) - bg.view({1, 3, 1, 1})).abs().max().item<double>(), 1e-6);
}

}  // namespace
}  // namespace p3d::texture
