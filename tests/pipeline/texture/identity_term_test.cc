// The identity term of the texture loss: faceres on real faces (test photos) and on synthetic
// images, its gradient against finite differences, and what it ignores (colour, finest pixels).

#include "pipeline/texture/identity_term.h"

#include <gtest/gtest.h>

#include <filesystem>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

namespace p3d::texture {
namespace {

namespace fs = std::filesystem;

std::shared_ptr<const FeatureNet> faceres_or_skip() {
  try {
    return identity_network();
  } catch (const Error& e) {
    if (e.code() == ErrorCode::kAssetMissing) return nullptr;
    throw;
  }
}

// A smooth face-like synthetic image: skin, two dark eyes, a mouth, with `shift` moving them.
torch::Tensor synthetic_face(int size, double shift) {
  cv::Mat image(size, size, CV_8UC3, cv::Scalar(150, 170, 210));
  const double s = size / 64.0;
  cv::ellipse(image, cv::Point(static_cast<int>(32 * s), static_cast<int>(34 * s)),
              cv::Size(static_cast<int>(22 * s), static_cast<int>(28 * s)), 0, 0, 360,
              cv::Scalar(120, 150, 200), -1, cv::LINE_AA);
  for (const int x : {22, 42}) {
    cv::circle(image, cv::Point(static_cast<int>((x + shift) * s), static_cast<int>(28 * s)),
               static_cast<int>(3 * s), cv::Scalar(40, 40, 50), -1, cv::LINE_AA);
  }
  cv::ellipse(image, cv::Point(static_cast<int>(32 * s), static_cast<int>((46 + shift) * s)),
              cv::Size(static_cast<int>(8 * s), static_cast<int>(2 * s)), 0, 0, 360,
              cv::Scalar(70, 60, 150), -1, cv::LINE_AA);
  cv::GaussianBlur(image, image, cv::Size(0, 0), 0.8 * s);
  return bgr_to_tensor(image);
}

TEST(IdentityTerm, ASameFaceIsCloserThanAnotherFace) {
  const auto net = faceres_or_skip();
  if (!net) GTEST_SKIP() << "faceres asset not installed";
  const fs::path photos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";
  if (!fs::exists(photos / "grace_hopper.jpg") || !fs::exists(photos / "astronaut.png")) {
    GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  }
  auto face = [&](const char* name, bool mirror) {
    cv::Mat image = core::read_image_file(photos / name, name);
    const face::FaceResult found = face::FaceAnalyzer::shared()->analyze(image);
    cv::Mat crop = style_face_region(image, found.face.landmarks68, 256).image;
    if (mirror) cv::flip(crop, crop, 1);
    return bgr_to_tensor(crop);
  };
  torch::NoGradGuard no_grad;
  const torch::Tensor grace = face("grace_hopper.jpg", false);
  const torch::Tensor target = identity_descriptor(*net, grace);
  ASSERT_EQ(target.numel(), 1024);
  EXPECT_NEAR(identity_loss(*net, grace, target).item<double>(), 0.0, 1e-5);
  const double mirrored =
      identity_loss(*net, face("grace_hopper.jpg", true), target).item<double>();
  const double other = identity_loss(*net, face("astronaut.png", false), target).item<double>();
  EXPECT_LT(mirrored, 0.5 * other) << mirrored << " vs " << other;
}

TEST(IdentityTerm, LooksAtLuminanceAboveTheFinestPixels) {
  const auto net = faceres_or_skip();
  if (!net) GTEST_SKIP() << "faceres asset not installed";
  torch::NoGradGuard no_grad;
  const torch::Tensor face = synthetic_face(128, 0);
  const torch::Tensor target = identity_descriptor(*net, face);
  // A colour change that keeps every pixel's luminance gives the very same descriptor.
  const torch::Tensor chroma = torch::tensor({0.587f * 0.114f, -0.299f * 0.114f, 0.0f})
                                   .view({1, 3, 1, 1});  // zero luminance: 0.299 r + 0.587 g
  EXPECT_NEAR(identity_loss(*net, face + chroma * 2.0, target).item<double>(), 0.0, 1e-4);
  // A one-pixel checkerboard of the same amplitude as a real change of the face barely counts.
  const torch::Tensor x = torch::arange(128).view({1, 1, 1, -1});
  const torch::Tensor y = torch::arange(128).view({1, 1, -1, 1});
  const torch::Tensor checker = ((x + y).remainder(2).to(torch::kFloat32) - 0.5f) * 0.3f;
  const double fine = identity_loss(*net, (face + checker).clamp(0, 1), target).item<double>();
  const double moved = identity_loss(*net, synthetic_face(128, 4), target).item<double>();
  EXPECT_LT(fine, 0.25 * moved) << fine << " vs " << moved;
}

TEST(IdentityTerm, GradientMatchesFiniteDifferences) {
  const auto net = faceres_or_skip();
  if (!net) GTEST_SKIP() << "faceres asset not installed";
  const torch::Tensor target = [&] {
    torch::NoGradGuard no_grad;
    return identity_descriptor(*net, synthetic_face(64, 3));
  }();
  const torch::Tensor image = synthetic_face(64, 0).requires_grad_(true);
  const torch::Tensor loss = identity_loss(*net, image, target);
  loss.backward();
  const torch::Tensor grad = image.grad();
  ASSERT_TRUE(torch::isfinite(grad).all().item<bool>());
  ASSERT_GT(grad.abs().sum().item<double>(), 0.0);
  torch::NoGradGuard no_grad;
  // Along the gradient and along a smooth random direction, central differences agree with it.
  torch::manual_seed(3);
  namespace F = torch::nn::functional;
  const torch::Tensor smooth =
      F::interpolate(torch::randn({1, 3, 8, 8}), F::InterpolateFuncOptions()
                                                     .size(std::vector<int64_t>{64, 64})
                                                     .mode(torch::kBilinear)
                                                     .align_corners(false));
  for (const torch::Tensor& d : {grad / grad.norm(), smooth / smooth.norm()}) {
    const double eps = 0.01;
    const double numeric = (identity_loss(*net, image + eps * d, target).item<double>() -
                            identity_loss(*net, image - eps * d, target).item<double>()) /
                           (2 * eps);
    const double analytic = (grad * d).sum().item<double>();
    EXPECT_NEAR(numeric, analytic, 0.15 * std::abs(analytic) + 2e-5);
  }
  // A small step down the gradient lowers the loss.
  const double step = 0.05 / grad.norm().item<double>();
  EXPECT_LT(identity_loss(*net, image - step * grad, target).item<double>(), loss.item<double>());
}

}  // namespace
}  // namespace p3d::texture
