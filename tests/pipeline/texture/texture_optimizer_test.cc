// The optimiser end to end on tiny inputs with a small fixed feature network, and the stage
// wrapper on a flat quad.

#include "pipeline/texture/texture_optimizer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <tuple>

#include "pipeline/texture/identity_term.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

// Two fixed random conv layers: cheap, but a real multi-layer hypercolumn.
class TinyNet : public FeatureNet {
 public:
  TinyNet() {
    torch::manual_seed(7);
    w1_ = torch::randn({8, 3, 3, 3}) * 0.5;
    w2_ = torch::randn({8, 8, 3, 3}) * 0.3;
  }
  std::vector<torch::Tensor> features(const torch::Tensor& image) const override {
    namespace F = torch::nn::functional;
    const torch::Tensor a = torch::relu(F::conv2d(image, w1_, F::Conv2dFuncOptions().padding(1)));
    const torch::Tensor b = torch::relu(F::conv2d(F::avg_pool2d(a, F::AvgPool2dFuncOptions(2)), w2_,
                                                  F::Conv2dFuncOptions().padding(1)));
    return {a, b};
  }
  std::string name() const override { return "tiny"; }

 private:
  torch::Tensor w1_, w2_;
};

// A view that shows the whole texture, slightly rotated so that pixels fall between texels.
ViewSampler whole_texture_view(int size) {
  cv::Mat uv(size, size, CV_32FC2), coverage(size, size, CV_32FC1, cv::Scalar(1.0f));
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const float u = (x + 0.5f) / size, v = (y + 0.5f) / size;
      uv.at<cv::Vec2f>(y, x) = {0.05f + 0.9f * u + 0.03f * v, 0.05f + 0.9f * v - 0.03f * u};
    }
  }
  return make_view_sampler(uv, coverage);
}

struct Problem {
  torch::Tensor content;
  std::vector<ViewSampler> views;
  StyleReference style;
  OptimizerSettings settings;
};

Problem tiny_problem() {
  Problem p;
  torch::manual_seed(1);
  // Content: bluish grey with texture; style: reds.
  p.content =
      (torch::tensor({0.3f, 0.4f, 0.6f}).view({1, 3, 1, 1}) + 0.1f * torch::randn({1, 3, 64, 64}))
          .clamp(0, 1);
  p.views = {whole_texture_view(32), whole_texture_view(24)};
  p.style.image =
      (torch::tensor({0.9f, 0.2f, 0.15f}).view({1, 3, 1, 1}) + 0.1f * torch::randn({1, 3, 40, 40}))
          .clamp(0, 1);
  p.style.mask = torch::ones({40, 40}, torch::kBool);
  p.settings.iterations = 40;
  p.settings.learning_rate = 0.02;
  p.settings.pyramid_levels = 4;
  p.settings.samples = 200;
  p.settings.style_samples = 300;
  p.settings.content_weight = 1.0;
  return p;
}

torch::Tensor run(const Problem& p, const IterationFn& progress = {},
                  const std::atomic<bool>* cancel = nullptr, const SnapshotFn& snapshot = {}) {
  static const TinyNet net;
  return optimize_texture(p.content, p.views, p.style, net, p.settings, progress, cancel, nullptr,
                          snapshot);
}

TEST(Pyramid, ReconstructsItsImage) {
  const torch::Tensor x = torch::rand({1, 3, 32, 32});
  const auto levels = build_pyramid(x, 4);
  ASSERT_EQ(levels.size(), 4u);
  EXPECT_EQ(levels.back().size(2), 4);
  EXPECT_LT((reconstruct_pyramid(levels) - x).abs().max().item<double>(), 1e-5);
  // The coarsest level is the image's 8x8 block means.
  EXPECT_NEAR(levels.back()[0][1][0][0].item<double>(),
              x[0][1].slice(0, 0, 8).slice(1, 0, 8).mean().item<double>(), 1e-5);
}

TEST(Optimizer, MovesThePaletteTowardsTheStyle) {
  const Problem p = tiny_problem();
  int calls = 0;
  const torch::Tensor out = run(p, [&](int done, int total) {
    ++calls;
    EXPECT_EQ(done, calls);
    EXPECT_EQ(total, 40);
  });
  EXPECT_EQ(calls, 40);
  ASSERT_EQ(out.sizes(), p.content.sizes());
  EXPECT_GE(out.min().item<double>(), 0.0);
  EXPECT_LE(out.max().item<double>(), 1.0);
  // The region the views show turns red: red up, blue down.
  const torch::Tensor before = p.content.slice(2, 8, 56).slice(3, 8, 56).mean({0, 2, 3});
  const torch::Tensor after = out.slice(2, 8, 56).slice(3, 8, 56).mean({0, 2, 3});
  EXPECT_GT(after[0].item<double>() - before[0].item<double>(), 0.1);
  EXPECT_LT(after[2].item<double>() - before[2].item<double>(), -0.1);
}

TEST(Optimizer, FirstStepMovesNoTexelByMoreThanTheRatePerLevel) {
  // Each level's values move by at most the learning rate in a step (Adam's first step is the
  // rate times the gradient's sign), so the texture moves by at most levels x rate; RMSprop
  // started from a zero square average moves 10x that and shreds the texture into noise.
  Problem p = tiny_problem();
  p.settings.iterations = 1;
  const double moved = (run(p) - p.content.clamp(0, 1)).abs().max().item<double>();
  EXPECT_GT(moved, 0.5 * p.settings.learning_rate);
  EXPECT_LE(moved, p.settings.pyramid_levels * p.settings.learning_rate + 1e-5);
}

// Mean step between neighbouring texels of `change`, per unit of its mean size: about 1 for
// per-texel noise, far less for a change that is smooth over several texels.
double roughness(const torch::Tensor& change) {
  using torch::indexing::Slice;
  const torch::Tensor dx = change.index({Slice(), Slice(), Slice(), Slice(1)}) -
                           change.index({Slice(), Slice(), Slice(), Slice(0, -1)});
  return dx.abs().mean().item<double>() / change.abs().mean().item<double>();
}

TEST(Optimizer, DetailLevelsKeepThePhotosFinestDetail) {
  // With the two finest of 4 levels kept, what the optimiser changes is built from the 16 x 16
  // level and coarser, upsampled: smooth from texel to texel. Optimising every level changes
  // single texels too.
  Problem p = tiny_problem();
  p.content = (0.5f + 0.1f * torch::randn({1, 3, 64, 64})).clamp(0.2, 0.8);
  p.settings.iterations = 10;
  p.settings.learning_rate = 0.005;
  p.settings.detail_levels = 2;
  const torch::Tensor kept = run(p) - p.content;
  p.settings.detail_levels = 0;
  const torch::Tensor free = run(p) - p.content;
  EXPECT_GT(kept.abs().mean().item<double>(), 0.005);  // it did move
  EXPECT_LT(roughness(kept), 0.5 * roughness(free));
  p.settings.detail_levels = p.settings.pyramid_levels;  // nothing left to optimise
  EXPECT_THROW(run(p), Error);
}

TEST(Optimizer, SnapshotsComeAtTheStartEveryNIterationsAndAtTheEnd) {
  Problem p = tiny_problem();
  p.settings.iterations = 7;
  p.settings.snapshot_every = 3;
  std::vector<int> at;
  torch::Tensor last;
  const torch::Tensor out = run(p, {}, nullptr, [&](int iteration, const torch::Tensor& t) {
    at.push_back(iteration);
    EXPECT_FALSE(t.requires_grad());
    if (iteration == 0) {
      EXPECT_TRUE(torch::allclose(t, p.content.clamp(0, 1), 1e-5, 1e-5));
    }
    last = t.clone();
  });
  EXPECT_EQ(at, (std::vector<int>{0, 3, 6, 7}));
  EXPECT_TRUE(torch::equal(last, out));
}

TEST(Optimizer, FixedSeedGivesIdenticalOutput) {
  Problem p = tiny_problem();
  p.settings.iterations = 12;
  p.settings.resample_every = 4;
  const torch::Tensor a = run(p), b = run(p);
  EXPECT_TRUE(torch::equal(a, b));
  p.settings.seed = 99;
  EXPECT_FALSE(torch::equal(a, run(p)));
}

TEST(Optimizer, CancelStopsWithinAnIteration) {
  const Problem p = tiny_problem();
  std::atomic<bool> cancel{false};
  int calls = 0;
  try {
    run(
        p,
        [&](int done, int) {
          ++calls;
          if (done == 3) cancel = true;
        },
        &cancel);
    FAIL() << "expected kCanceled";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kCanceled);
  }
  EXPECT_EQ(calls, 3);
}

TEST(Optimizer, RejectsUnusableInput) {
  Problem p = tiny_problem();
  p.style.mask = torch::zeros({40, 40}, torch::kBool);
  EXPECT_THROW(run(p), Error);
  p = tiny_problem();
  p.content = torch::rand({1, 3, 60, 60});  // not divisible by 2^3
  EXPECT_THROW(run(p), Error);
}

TEST(Optimizer, GuideTermPullsItsRegionTowardsItsTarget) {
  // A green target over the left half of each view: with the guide the left half ends greener
  // than without it, and greener against the right half, which the mask leaves out (the
  // coarse levels span both halves, so the right one moves a little too).
  Problem p = tiny_problem();
  const torch::Tensor plain = run(p);
  p.settings.guide.weight = 20;
  for (const ViewSampler& v : p.views) {
    p.settings.guide.targets.push_back(
        torch::tensor({0.1f, 0.9f, 0.2f}).view({1, 3, 1, 1}).expand({1, 3, v.height(), v.width()}));
    torch::Tensor mask = torch::zeros({v.height(), v.width()});
    mask.slice(1, 0, v.width() / 2).fill_(1.0);
    p.settings.guide.masks.push_back(mask);
  }
  const torch::Tensor guided = run(p);
  const auto green = [](const torch::Tensor& t, int64_t x0, int64_t x1) {
    return t.slice(2, 12, 52).slice(3, x0, x1).mean({0, 2, 3})[1].item<double>();
  };
  EXPECT_GT(green(guided, 8, 28) - green(plain, 8, 28), 0.1);
  EXPECT_GT(
      (green(guided, 8, 28) - green(guided, 40, 56)) - (green(plain, 8, 28) - green(plain, 40, 56)),
      0.1);
  // A target for one view only is refused.
  p.settings.guide.targets.pop_back();
  EXPECT_THROW(run(p), Error);
}

TEST(Optimizer, IdentityGuideKeepsTheContentViewsFaceDescriptor) {
  std::shared_ptr<const FeatureNet> faceres;
  try {
    faceres = identity_network();
  } catch (const Error& e) {
    if (e.code() == ErrorCode::kAssetMissing) GTEST_SKIP() << e.what();
    throw;
  }
  Problem p = tiny_problem();
  // A content texture with a face-like layout (dark eyes and mouth on skin), so that faceres
  // has something to keep while the style turns it red.
  using torch::indexing::Slice;
  p.content = torch::tensor({0.8f, 0.65f, 0.55f}).view({1, 3, 1, 1}).repeat({1, 1, 64, 64});
  for (const int x : {18, 40})
    p.content.index_put_({0, Slice(), Slice(20, 26), Slice(x, x + 6)}, 0.1f);
  p.content.index_put_({0, Slice(), Slice(42, 46), Slice(24, 40)}, 0.3f);
  p.views = {whole_texture_view(48), whole_texture_view(40)};
  p.settings.iterations = 30;
  const auto cosine_to_content = [&](const torch::Tensor& texture) {
    torch::NoGradGuard no_grad;
    const torch::Tensor bg = torch::full({3}, 0.5f);
    return 1.0 -
           identity_loss(*faceres, render_view(texture, p.views[0], bg),
                         identity_descriptor(*faceres, render_view(p.content, p.views[0], bg)))
               .item<double>();
  };
  const torch::Tensor plain = run(p);
  p.settings.identity.net = faceres.get();
  p.settings.identity.views = {0, 1};
  p.settings.identity.weight = 0;  // off: the same run as without the guide
  EXPECT_TRUE(torch::equal(run(p), plain));
  p.settings.identity.weight = 4;
  p.settings.identity.every = 1;
  const torch::Tensor guided = run(p);
  const double without = cosine_to_content(plain), with = cosine_to_content(guided);
  EXPECT_GT(with, without + 0.5 * (1.0 - without)) << without << " -> " << with;
  p.settings.identity.views = {5};  // not a view of the bank
  EXPECT_THROW(run(p), Error);
}

// A flat quad in the photo's frame, facing the camera, UVs spanning the texture.
render::Mesh quad() {
  render::Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << 0, 0, 0, 100, 0, 0, 100, 100, 0, 0, 100, 0;
  m.faces.resize(2, 3);
  m.faces << 0, 2, 1, 0, 3, 2;
  m.uv.resize(4, 2);
  m.uv << 0, 0, 1, 0, 1, 1, 0, 1;
  return m;
}

Landmarks68 box_landmarks(double x0, double y0, double size) {
  Landmarks68 points;
  for (int i = 0; i < 68; ++i) {
    const double a = 2 * M_PI * i / 68;
    points.push_back(
        {x0 + size * (0.5 + 0.5 * std::cos(a)), y0 + size * (0.5 + 0.5 * std::sin(a))});
  }
  return points;
}

// Stage options small enough for a test: 64 px views of a 128 texture, few samples.
TextureStageOptions tiny_stage_options(int iterations, int views) {
  TextureStageOptions o;
  o.iterations = iterations;
  o.view_size = 64;
  o.texture_size = 128;
  o.view_count = views;
  o.samples = 64;
  o.style_samples = 128;
  o.feature_net = "vgg16-random";
  return o;
}

TEST(TextureStage, StylizesAQuadThroughRenderedViews) {
  const TextureStageOptions o = tiny_stage_options(3, 2);
  const cv::Mat content(100, 100, CV_8UC3, cv::Scalar(200, 120, 60));
  cv::Mat style(80, 80, CV_8UC3);
  cv::randu(style, cv::Scalar::all(0), cv::Scalar::all(255));
  int calls = 0;
  const TextureStageResult r = run_texture_stage(
      quad(), content, style, box_landmarks(10, 10, 60), o, [&](int, int) { ++calls; }, nullptr);
  EXPECT_EQ(calls, 3);
  EXPECT_EQ(r.feature_net, "vgg16-random");
  ASSERT_EQ(r.texture.type(), CV_8UC3);
  EXPECT_EQ(r.texture.rows, 128);
  EXPECT_EQ(r.texture.cols, 128);
  // Optimised, so no longer the flat content colour where the views look.
  cv::Scalar mean, stddev;
  cv::meanStdDev(r.texture(cv::Rect(32, 32, 64, 64)), mean, stddev);
  EXPECT_GT(stddev[0] + stddev[1] + stddev[2], 0.5);
}

TEST(TextureStage, KeepsTheLevelsItsViewsDoNotResolve) {
  // A 64 px view of the quad in a 512 texture: about 8 texels a pixel, so the three finest
  // levels keep the photo's detail; in a 128 texture, 2 a pixel: one level.
  TextureStageOptions o = tiny_stage_options(1, 1);
  const cv::Mat content(100, 100, CV_8UC3, cv::Scalar(200, 120, 60));
  const cv::Mat style(80, 80, CV_8UC3, cv::Scalar(20, 40, 200));
  for (const auto& [size, ratio, levels] : {std::tuple{512, 8.0, 3}, {128, 2.0, 1}}) {
    o.texture_size = size;
    const TextureStageResult r =
        run_texture_stage(quad(), content, style, box_landmarks(10, 10, 60), o, {}, nullptr);
    EXPECT_NEAR(r.texels_per_pixel, ratio, 0.15 * ratio) << size;
    EXPECT_EQ(r.detail_levels, levels) << size;
  }
  o.detail_levels = 0;
  EXPECT_EQ(run_texture_stage(quad(), content, style, box_landmarks(10, 10, 60), o, {}, nullptr)
                .detail_levels,
            0);
}

TEST(TextureStage, OptionsAndPresetsAreChecked) {
  for (const char* name : {"fast", "default", "high"})
    EXPECT_NO_THROW(texture_preset(name).Check());
  EXPECT_THROW(texture_preset("ultra"), Error);
  TextureStageOptions o;
  o.texture_size = 1000;
  EXPECT_THROW(o.Check(), Error);
  o = {};
  o.view_size = 16;
  EXPECT_THROW(o.Check(), Error);
  const cv::Mat img(64, 64, CV_8UC3, cv::Scalar::all(128));
  o = {};
  o.feature_net = "vgg16-random";
  EXPECT_THROW(run_texture_stage(quad(), img, img, Landmarks68(5), o, {}, nullptr), Error);
}

TEST(TextureStage, FaceresIsTheIdentityNetworkNotAStyleNetwork) {
  TextureStageOptions o = tiny_stage_options(1, 1);
  o.feature_net = "faceres";
  const cv::Mat img(100, 100, CV_8UC3, cv::Scalar::all(128));
  try {
    run_texture_stage(quad(), img, img, box_landmarks(10, 10, 60), o, {}, nullptr);
    FAIL() << "faceres accepted as a style network";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("identity"), std::string::npos) << e.what();
  }
}

TEST(TextureStage, IdentityTermFollowsTheLikenessControl) {
  TextureStageOptions o = tiny_stage_options(2, 3);
  const cv::Mat content(100, 100, CV_8UC3, cv::Scalar(200, 120, 60));
  const cv::Mat style(80, 80, CV_8UC3, cv::Scalar(20, 40, 200));
  const auto run_stage = [&] {
    return run_texture_stage(quad(), content, style, box_landmarks(10, 10, 60), o, {}, nullptr);
  };
  TextureStageResult r = run_stage();
  EXPECT_GE(r.identity_views, 1);  // the frontal view at least
  EXPECT_EQ(r.identity_every, 2);
  EXPECT_DOUBLE_EQ(r.identity_loss_weight, 1.0);
  o.content_weight = 2;
  EXPECT_DOUBLE_EQ(run_stage().identity_loss_weight, 2.0);
  o.identity_weight = 0;
  r = run_stage();
  EXPECT_EQ(r.identity_views, 0);
  EXPECT_EQ(r.identity_loss_weight, 0.0);
  o.identity_weight = 1;
  o.flat = true;  // the 2D baseline's one view is the texture chart, not a face
  EXPECT_EQ(run_stage().identity_views, 0);
}

TEST(TextureStage, ViewAnglesStayInThePaperRange) {
  const auto views = draw_view_angles(50, 3);
  ASSERT_EQ(views.size(), 50u);
  EXPECT_EQ(views[0].yaw_deg, 0.0);
  EXPECT_EQ(views[0].pitch_deg, 0.0);
  double max_yaw = 0;
  for (const auto& v : views) {
    EXPECT_LE(std::abs(v.yaw_deg), 30.0);
    EXPECT_LE(std::abs(v.pitch_deg), 20.0);
    max_yaw = std::max(max_yaw, std::abs(v.yaw_deg));
  }
  EXPECT_GT(max_yaw, 20.0);
  EXPECT_EQ(draw_view_angles(50, 3)[7].yaw_deg, views[7].yaw_deg);
}

TEST(TextureStage, DefaultNetworkFollowsTheEnvironment) {
  ::unsetenv("PORTRAIT3D_VGG16");
  EXPECT_EQ(resolve_feature_net(""), "centernet");
  ::setenv("PORTRAIT3D_VGG16", "/some/vgg16-397923af.pth", 1);
  EXPECT_EQ(resolve_feature_net(""), "vgg16:/some/vgg16-397923af.pth");
  EXPECT_EQ(resolve_feature_net("facemesh+softmax"), "facemesh+softmax");
  ::unsetenv("PORTRAIT3D_VGG16");
}

}  // namespace
}  // namespace p3d::texture
