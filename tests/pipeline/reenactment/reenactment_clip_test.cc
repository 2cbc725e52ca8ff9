#include "pipeline/reenactment/reenactment_clip.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "pipeline/geometry/face_topology.h"
#include "tests/pipeline/geometry/synthetic_face.h"

namespace p3d::reenactment {
namespace {

TEST(ReenactmentClipTest, AFineTextureIsAveragedNotAliased) {
  const geometry::FaceTopology t = geometry::load_face_topology();
  const geometry::Subdivision s = geometry::subdivide(t.faces, geometry::kFaceMeshPoints, 1);
  Rig rig;
  rig.mesh = geometry::dense_face_mesh(s, t.uv, geometry::testing::dome_points(t));
  rig.rest = rig.mesh.vertices;
  Motion still;  // one tracked frame, no targets, no turn
  still.frames = {0};
  still.weights = {{}};
  still.rotations = {Eigen::Quaterniond::Identity()};
  // A checkerboard of single texels, far finer than the frame's pixels: sampled once per pixel
  // it reads as noise from black to white; averaged over the pixel, as mid grey.
  cv::Mat checker(512, 512, CV_8UC3);
  for (int y = 0; y < checker.rows; ++y) {
    for (int x = 0; x < checker.cols; ++x)
      checker.at<cv::Vec3b>(y, x) = cv::Vec3b::all((x + y) % 2 ? 255 : 0);
  }
  const cv::Mat frame = render_frame(rig, checker, still, 0, 96);
  ASSERT_EQ(frame.size(), cv::Size(96, 96));
  cv::Mat grey;
  cv::cvtColor(frame(cv::Rect(32, 32, 32, 32)), grey, cv::COLOR_BGR2GRAY);  // inside the head
  cv::Scalar mean, spread;
  cv::meanStdDev(grey, mean, spread);
  EXPECT_NEAR(mean[0], 127, 20);
  EXPECT_LT(spread[0], 30);  // 41 drawn at the frame's size, 18 at twice it
}

}  // namespace
}  // namespace p3d::reenactment
