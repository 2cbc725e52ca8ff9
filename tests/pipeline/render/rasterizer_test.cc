#include <cmath>

#include <gtest/gtest.h>

#include "pipeline/render/camera.h"
#include "pipeline/render/mesh.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"

namespace p3d::render {
namespace {

// An axis-aligned square [x0, x1] x [y0, y1] at depth z, facing the camera, uv spanning
// [0, 1]^2 (u along x, v along y).
Mesh square(double x0, double y0, double x1, double y1, double z) {
  Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << x0, y0, z, x1, y0, z, x1, y1, z, x0, y1, z;
  m.uv.resize(4, 2);
  m.uv << 0, 0, 1, 0, 1, 1, 0, 1;
  // Counter-clockwise seen from -z means (b - a) x (c - a) along -z.
  m.faces.resize(2, 3);
  m.faces << 0, 2, 1, 0, 3, 2;
  return m;
}

Mesh concat(const Mesh& a, const Mesh& b) {
  Mesh m;
  m.vertices.resize(a.vertices.rows() + b.vertices.rows(), 3);
  m.vertices << a.vertices, b.vertices;
  m.uv.resize(a.uv.rows() + b.uv.rows(), 2);
  m.uv << a.uv, b.uv;
  m.faces.resize(a.faces.rows() + b.faces.rows(), 3);
  m.faces << a.faces, (b.faces.array() + static_cast<int>(a.vertices.rows())).matrix();
  return m;
}

TEST(MeshTest, NormalsOfTheSquareFaceTheCamera) {
  const Mesh m = square(0, 0, 10, 10, 5);
  const Vertices n = vertex_normals(m);
  for (int i = 0; i < 4; ++i) EXPECT_NEAR(n(i, 2), -1.0, 1e-12);
  Mesh bad = m;
  bad.faces(0, 0) = 7;
  EXPECT_THROW(validate_mesh(bad), Error);
}

TEST(RasterizerTest, CoverageUvAndDepthOfASquare) {
  // Edges at x = 2.0 and x = 12.0: pixel 2 and 12 are half covered with 4x4 samples
  // (pixel i spans [i - 0.5, i + 0.5]).
  const Mesh m = square(2.0, 3.5, 12.0, 13.5, 7.0);
  RenderOptions options;
  options.supersample = 4;
  options.texture_width = 100;
  options.texture_height = 200;
  const RenderBuffers b = render(m, photo_camera(20, 20), options);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(8, 7), 1.0f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(8, 2), 0.5f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(8, 12), 0.5f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(8, 1), 0.0f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(2, 7), 0.0f);
  EXPECT_EQ(b.triangle.at<int>(2, 7), -1);
  EXPECT_TRUE(std::isinf(b.depth.at<float>(2, 7)));
  EXPECT_FLOAT_EQ(b.depth.at<float>(8, 7), 7.0f);
  EXPECT_GE(b.triangle.at<int>(8, 7), 0);
  // uv is affine over the square: u = (x - 2) / 10, v = (y - 3.5) / 10, in texels.
  const cv::Vec2f uv = b.uv.at<cv::Vec2f>(8, 7);
  EXPECT_NEAR(uv[0], (7.0 - 2.0) / 10.0 * 100, 1e-3);
  EXPECT_NEAR(uv[1], (8.0 - 3.5) / 10.0 * 200, 1e-3);
}

TEST(RasterizerTest, NearerSurfaceWinsAndBackFacesCanBeCulled) {
  const Mesh far_square = square(0, 0, 10, 10, 9.0);
  const Mesh near_square = square(5, 0, 15, 10, 1.0);
  const Mesh both = concat(far_square, near_square);
  for (const Mesh& m : {both, concat(near_square, far_square)}) {
    const SampleBuffers s = rasterize(m.vertices, m.faces, 20, 20);
    EXPECT_FLOAT_EQ(s.depth.at<float>(5, 7), 1.0f);
    EXPECT_FLOAT_EQ(s.depth.at<float>(5, 2), 9.0f);
  }
  Mesh flipped = near_square;
  flipped.faces.col(1).swap(flipped.faces.col(2));
  EXPECT_GE(rasterize(flipped.vertices, flipped.faces, 20, 20).triangle.at<int>(5, 7), 0);
  EXPECT_EQ(rasterize(flipped.vertices, flipped.faces, 20, 20, true).triangle.at<int>(5, 7), -1);
  EXPECT_GE(rasterize(near_square.vertices, near_square.faces, 20, 20, true).triangle.at<int>(5, 7),
            0);
}

TEST(RasterizerTest, AnEdgePixelTakesItsTexelsFromTheNearerSurfaceOnly) {
  // Pixel 5 spans x in [4.5, 5.5]; with 4x4 samples half of them hit the near square (from
  // x = 5) and half the far one behind it. Its texels are the near square's, u = (x - 5) / 10 at
  // x = 5.125 and 5.375, not a mean with the far square's u = x / 10 (25 texels, a texel of
  // neither surface).
  const Mesh m = concat(square(0, 0, 10, 10, 9.0), square(5, 0, 15, 10, 1.0));
  RenderOptions options;
  options.supersample = 4;
  options.texture_width = 100;
  const RenderBuffers b = render(m, photo_camera(20, 20), options);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(5, 5), 1.0f);
  EXPECT_NEAR(b.uv.at<cv::Vec2f>(5, 5)[0], 0.025 * 100, 1e-3);
  // Inside the far square's visible part, its own two faces still average together.
  EXPECT_NEAR(b.uv.at<cv::Vec2f>(5, 2)[0], 0.2 * 100, 1e-3);
}

TEST(RasterizerTest, AMeshPartlyOutsideTheViewIsClippedAndOneOutsideLeavesItEmpty) {
  // Only the mesh's screen box is sampled: the box must start at the view's edge for a mesh
  // that crosses it, and its offset must not shift the texels of the pixels it covers.
  const Mesh m = square(-5.0, 3.0, 12.0, 25.0, 7.0);
  RenderOptions options;
  options.supersample = 4;
  options.texture_width = 170;
  const RenderBuffers b = render(m, photo_camera(20, 20), options);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(19, 0), 1.0f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(8, 12), 0.5f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(8, 13), 0.0f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(3, 0), 0.5f);
  EXPECT_FLOAT_EQ(b.coverage.at<float>(2, 0), 0.0f);
  // u = (x + 5) / 17, in texels of a 170-wide texture.
  EXPECT_NEAR(b.uv.at<cv::Vec2f>(8, 0)[0], 50.0, 1e-3);
  EXPECT_NEAR(b.uv.at<cv::Vec2f>(8, 7)[0], 120.0, 1e-3);

  const RenderBuffers outside = render(square(30, 30, 40, 40, 7.0), photo_camera(20, 20));
  EXPECT_EQ(cv::countNonZero(outside.coverage), 0);
  EXPECT_EQ(cv::countNonZero(outside.triangle + 1), 0);
}

TEST(RasterizerTest, BarycentricsInterpolateThePosition) {
  Mesh m;
  m.vertices.resize(3, 3);
  m.vertices << 1, 1, 0, 1, 17, 3, 15, 2, 6;
  m.faces.resize(1, 3);
  m.faces << 0, 1, 2;
  const SampleBuffers s = rasterize(m.vertices, m.faces, 20, 20);
  int hits = 0;
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 20; ++x) {
      if (s.triangle.at<int>(y, x) < 0) continue;
      ++hits;
      const cv::Vec2f b = s.barycentric.at<cv::Vec2f>(y, x);
      const Eigen::Vector3d p = (1 - b[0] - b[1]) * m.vertices.row(0) + b[0] * m.vertices.row(1) +
                                b[1] * m.vertices.row(2);
      EXPECT_NEAR(p.x(), x, 1e-4);
      EXPECT_NEAR(p.y(), y, 1e-4);
      EXPECT_NEAR(p.z(), s.depth.at<float>(y, x), 1e-4);
    }
  }
  EXPECT_GT(hits, 80);  // about half of the 14 x 16 box
}

TEST(CameraTest, OrbitCameraCentresAndTurnsTheMesh) {
  // A nose: a point in front (smaller z) of a square.
  Mesh m = square(0, 0, 100, 100, 50);
  m.vertices.conservativeResize(5, 3);
  m.vertices.row(4) << 50, 50, 0;
  const Camera front = orbit_camera(m, 0, 0, 64, 64, 0.5);
  const Vertices s0 = project(front, m.vertices);
  EXPECT_NEAR(s0(4, 0), 31.5, 1e-9);
  EXPECT_NEAR(s0(4, 1), 31.5, 1e-9);
  EXPECT_NEAR(s0(1, 0) - s0(0, 0), 32.0, 1e-9);
  const Vertices right = project(orbit_camera(m, 30, 0, 64, 64, 0.5), m.vertices);
  EXPECT_GT(right(4, 0), s0(4, 0) + 1);  // the nose moves to the viewer's right
  const Vertices up = project(orbit_camera(m, 0, 20, 64, 64, 0.5), m.vertices);
  EXPECT_LT(up(4, 1), s0(4, 1) - 1);  // positive pitch: the face looks up
  // The rotated view direction still sees the square's front.
  const Camera turned = orbit_camera(m, 30, 20, 64, 64);
  EXPECT_LT(face_normals(m).row(0).dot(turned.view_direction()), 0);
  EXPECT_THROW(orbit_camera(m, 0, 0, 0, 64), Error);
}

TEST(ShadeTest, TextureShowsInsideAndBackgroundOutside) {
  const Mesh m = square(2, 2, 17, 17, 1);
  RenderOptions options;
  options.texture_width = options.texture_height = 8;
  const RenderBuffers b = render(m, photo_camera(20, 20), options);
  cv::Mat texture(8, 8, CV_8UC3, cv::Scalar(10, 20, 30));
  texture(cv::Rect(4, 0, 4, 8)).setTo(cv::Scalar(200, 100, 50));  // right half
  const cv::Mat img = shade(b, texture, cv::Scalar(0, 0, 255));
  EXPECT_EQ(img.at<cv::Vec3b>(10, 4), cv::Vec3b(10, 20, 30));
  EXPECT_EQ(img.at<cv::Vec3b>(10, 15), cv::Vec3b(200, 100, 50));
  EXPECT_EQ(img.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 255));
}

}  // namespace
}  // namespace p3d::render
