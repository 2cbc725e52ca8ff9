#include "pipeline/evaluation/pose_evaluation.h"

#include <cmath>

#include <gtest/gtest.h>

#include "proto/error.h"

namespace p3d::evaluation {
namespace {

render::Mesh four_points() {
  render::Mesh m;
  m.vertices.resize(4, 3);
  m.vertices << -1, -1, 0, 1, -1, 0, 1, 1, 0.5, -1, 1, 0.5;
  m.uv = render::TexCoords::Zero(4, 2);
  m.faces.resize(2, 3);
  m.faces << 0, 2, 1, 0, 3, 2;
  return m;
}

TEST(ReadingSpread, IsZeroForMirrorImageReadingsAndTheirDisagreementOtherwise) {
  const nlohmann::json reading = {{"found", true}, {"yaw_proxy", -0.06}, {"jaw_balance", 0.42}};
  const nlohmann::json same = {{"found", true}, {"yaw_proxy", 0.06}, {"jaw_balance", 0.58}};
  const nlohmann::json spread = reading_spread(reading, same);
  EXPECT_NEAR(spread["yaw_proxy"].get<double>(), 0, 1e-12);
  EXPECT_NEAR(spread["jaw_balance"].get<double>(), 0, 1e-12);
  const nlohmann::json other = {{"found", true}, {"yaw_proxy", 0.15}, {"jaw_balance", 0.65}};
  EXPECT_NEAR(reading_spread(reading, other)["yaw_proxy"].get<double>(), 0.09, 1e-12);
  EXPECT_NEAR(reading_spread(reading, other)["jaw_balance"].get<double>(), 0.07, 1e-12);
  EXPECT_TRUE(reading_spread(reading, {{"found", false}}).is_null());
}

TEST(ShapeRms, IgnoresPlaceAndSizeButNotShapeOrTurn) {
  const render::Mesh reference = four_points();
  render::Mesh moved = reference;
  moved.vertices = (reference.vertices * 3.0).rowwise() + Eigen::RowVector3d(10, -4, 7);
  EXPECT_NEAR(shape_rms(moved, reference), 0.0, 1e-12);

  // One corner pushed 0.4 deeper: after centring, the RMS over 4 points of a 0.4 move less its
  // share of the centroid (0.1 on each point), over the width 2.
  render::Mesh deeper = reference;
  deeper.vertices(0, 2) += 0.4;
  const double expected = std::sqrt((0.3 * 0.3 + 3 * 0.1 * 0.1) / 4) / 2;
  EXPECT_NEAR(shape_rms(deeper, reference), expected, 0.01);

  // A turned copy is not the frontal result.
  render::Mesh turned = reference;
  const double c = std::cos(0.3), s = std::sin(0.3);
  for (int i = 0; i < 4; ++i) {
    const double x = reference.vertices(i, 0), z = reference.vertices(i, 2);
    turned.vertices(i, 0) = c * x + s * z;
    turned.vertices(i, 2) = -s * x + c * z;
  }
  EXPECT_GT(shape_rms(turned, reference), 0.05);

  render::Mesh fewer = reference;
  fewer.vertices = reference.vertices.topRows(3);
  EXPECT_THROW(shape_rms(fewer, reference), Error);
}

}  // namespace
}  // namespace p3d::evaluation
