#include <cmath>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/geometry/canonical_texture.h"
#include "pipeline/geometry/face_topology.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"
#include "tests/pipeline/geometry/synthetic_face.h"

namespace p3d::geometry {
namespace {

// PSNR over the pixels where mask is set.
double masked_psnr(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  diff.convertTo(diff, CV_64FC3);
  diff = diff.mul(diff);
  const double n = cv::countNonZero(mask) * 3.0;
  const cv::Scalar sum = cv::sum(diff.setTo(cv::Scalar::all(0), ~mask));
  const double mse = (sum[0] + sum[1] + sum[2]) / n;
  return 10.0 * std::log10(255.0 * 255.0 / std::max(mse, 1e-12));
}

TEST(CanonicalTextureTest, RenderingTheTexturedMeshReproducesThePhoto) {
  const FaceTopology t = load_face_topology();
  const Subdivision s = subdivide(t.faces, kFaceMeshPoints, 2);
  const render::Mesh mesh = dense_face_mesh(s, t.uv, testing::dome_points(t));
  const cv::Mat photo = testing::synthetic_photo();
  TextureOptions options;
  options.size = 512;
  const CanonicalTexture tex = project_texture(mesh, photo, options);
  ASSERT_EQ(tex.texture.size(), cv::Size(512, 512));
  EXPECT_GT(tex.photo_fraction, 0.9);

  render::RenderOptions ro;
  ro.texture_width = ro.texture_height = options.size;
  const render::RenderBuffers b =
      render::render(mesh, render::photo_camera(photo.cols, photo.rows), ro);
  const cv::Mat rendered = render::shade(b, tex.texture);
  cv::Mat inside = b.coverage >= 1.0f;
  cv::erode(inside, inside, cv::Mat(), cv::Point(-1, -1), 2);
  ASSERT_GT(cv::countNonZero(inside), 30000);
  EXPECT_GE(masked_psnr(rendered, photo, inside), 25.0);
  // The check is sharp: a texture from another photo fails it.
  const CanonicalTexture other = project_texture(mesh, 255 - photo, options);
  EXPECT_LT(masked_psnr(render::shade(b, other.texture), photo, inside), 15.0);
}

TEST(CanonicalTextureTest, HiddenSideIsMirroredAndNothingIsLeftBlack) {
  const FaceTopology t = load_face_topology();
  const Subdivision s = subdivide(t.faces, kFaceMeshPoints, 1);
  // Turned far enough that one cheek faces away from the photo.
  const render::Mesh mesh = dense_face_mesh(s, t.uv, testing::dome_points(t, 256, 256, 300, 50));
  TextureOptions options;
  options.size = 256;
  const CanonicalTexture tex = project_texture(mesh, testing::synthetic_photo(), options);
  EXPECT_GT(tex.mirrored_fraction, 0.05);
  EXPECT_LT(tex.photo_fraction, 0.95);
  // The photo's values lie in [40, 215]: any texel outside that range was not filled.
  cv::Mat grey;
  cv::cvtColor(tex.texture, grey, cv::COLOR_BGR2GRAY);
  double lo = 0, hi = 0;
  cv::minMaxLoc(tex.texture.reshape(1), &lo, &hi);
  EXPECT_GE(lo, 35);
  EXPECT_LE(hi, 220);
  // A mostly mirrored texel is mostly what its mirror image got from the photo (the blend keeps
  // a little of its own grazing view): far closer to it than texels a few steps away are.
  double to_mirror = 0, to_neighbour = 0;
  int n = 0;
  for (int y = 0; y < options.size; y += 7) {
    for (int x = 8; x < options.size - 8; ++x) {
      if (tex.source.at<uint8_t>(y, x) != kTexelMirrored) continue;
      const int m = options.size - 1 - x;
      EXPECT_EQ(tex.source.at<uint8_t>(y, m), kTexelPhoto);
      const cv::Vec3d c = tex.texture.at<cv::Vec3b>(y, x);
      to_mirror += cv::norm(c - cv::Vec3d(tex.texture.at<cv::Vec3b>(y, m)), cv::NORM_L1);
      to_neighbour += cv::norm(cv::Vec3d(tex.texture.at<cv::Vec3b>(y, m + 8)) -
                                   cv::Vec3d(tex.texture.at<cv::Vec3b>(y, m)),
                               cv::NORM_L1);
      ++n;
    }
  }
  ASSERT_GT(n, 50);
  EXPECT_LT(to_mirror, 0.5 * to_neighbour) << to_mirror / n << " vs " << to_neighbour / n;
}

TEST(CanonicalTextureTest, AFrontalFaceKeepsItsOwnColours) {
  const FaceTopology t = load_face_topology();
  const Subdivision s = subdivide(t.faces, kFaceMeshPoints, 1);
  const render::Mesh mesh = dense_face_mesh(s, t.uv, testing::dome_points(t));
  TextureOptions options;
  options.size = 256;
  const CanonicalTexture tex = project_texture(mesh, testing::synthetic_photo(), options);
  EXPECT_LT(tex.mirrored_fraction, 0.02);
  EXPECT_GT(tex.photo_fraction, 0.9);
}

TEST(CanonicalTextureTest, MirrorBlendTrustsTheBetterSeenSide) {
  EXPECT_EQ(mirror_blend(0.9, 0.9).mirror, 0.0);  // both seen squarely: own colours
  EXPECT_EQ(mirror_blend(0.6, 0.1).own, 1.0);
  const MirrorBlend grazing = mirror_blend(0.25, 0.9);
  EXPECT_GT(grazing.mirror, 3 * grazing.own);
  EXPECT_EQ(mirror_blend(0.0, 0.9).own, 0.0);
  EXPECT_GT(mirror_blend(0.0, 0.9).mirror, 0.99);
  const MirrorBlend neither = mirror_blend(0.0, 0.0);
  EXPECT_EQ(neither.own + neither.mirror, 0.0);
  EXPECT_EQ(mirror_blend(0.1, 0.15).own, 1.0);  // grazing on both sides: as seen
}

TEST(CanonicalTextureTest, PullPushFillsHolesSmoothly) {
  cv::Mat image(32, 32, CV_32FC3, cv::Scalar::all(0)), weight(32, 32, CV_32F, cv::Scalar(0));
  image(cv::Rect(0, 0, 16, 32)).setTo(cv::Scalar(100, 100, 100));
  weight(cv::Rect(0, 0, 16, 32)).setTo(1.0);
  image(cv::Rect(31, 0, 1, 32)).setTo(cv::Scalar(200, 200, 200));
  weight(cv::Rect(31, 0, 1, 32)).setTo(1.0);
  const cv::Mat filled = pull_push_fill(image, weight);
  EXPECT_FLOAT_EQ(filled.at<cv::Vec3f>(5, 3)[0], 100.0f);  // known texels kept
  const float mid = filled.at<cv::Vec3f>(16, 24)[0];
  EXPECT_GT(mid, 100.0f);
  EXPECT_LT(mid, 200.0f);
}

TEST(CanonicalTextureTest, RejectsBadInput) {
  const FaceTopology t = load_face_topology();
  const Subdivision s = subdivide(t.faces, kFaceMeshPoints, 0);
  const render::Mesh mesh = dense_face_mesh(s, t.uv, testing::dome_points(t));
  EXPECT_THROW(project_texture(mesh, cv::Mat(), {}), Error);
  // A mesh far outside the photo: nothing to project.
  render::Mesh away = mesh;
  away.vertices.col(0).array() += 5000;
  EXPECT_THROW(project_texture(away, testing::synthetic_photo(), {}), Error);
}

}  // namespace
}  // namespace p3d::geometry
