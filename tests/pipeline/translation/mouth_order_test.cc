#include "pipeline/translation/mouth_order.h"

#include <gtest/gtest.h>

namespace p3d::translation {
namespace {

// A mouth of three columns (outer upper, inner upper, inner lower, outer lower) at heights
// given per column; every other point at the origin.
Landmarks mouth(double outer_up, double inner_up, double inner_down, double outer_down) {
  Landmarks l(kLandmarkCount, Point2{0, 0});
  const int columns[3][4] = {{50, 61, 67, 58}, {51, 62, 66, 57}, {52, 63, 65, 56}};
  for (int c = 0; c < 3; ++c) {
    const double x = 10.0 * c;
    l[columns[c][0]] = {x, outer_up};
    l[columns[c][1]] = {x, inner_up};
    l[columns[c][2]] = {x, inner_down};
    l[columns[c][3]] = {x, outer_down};
  }
  return l;
}

TEST(MouthOrder, CrossedInnerLipsMeetAtTheirMeanHeight) {
  Landmarks l = mouth(90, 110, 100, 120);  // inner upper 10 px below inner lower
  const MouthOrderReport report = keep_mouth_order(l);
  EXPECT_DOUBLE_EQ(report.crossed_px, 10);
  EXPECT_EQ(report.moved_points, 6);
  for (int i : {61, 62, 63, 65, 66, 67}) EXPECT_DOUBLE_EQ(l[i][1], 105) << i;
  EXPECT_DOUBLE_EQ(l[51][1], 90);  // outer lips in order: kept
  EXPECT_DOUBLE_EQ(l[57][1], 120);
  EXPECT_DOUBLE_EQ(l[62][0], 10);  // only heights change
}

TEST(MouthOrder, AnOuterLipBeyondTheInnerOnesIsMovedOntoThem) {
  Landmarks l = mouth(108, 110, 100, 102);  // outer edges inside the merged inner line
  const MouthOrderReport report = keep_mouth_order(l);
  EXPECT_EQ(report.moved_points, 12);
  EXPECT_DOUBLE_EQ(l[51][1], 105);
  EXPECT_DOUBLE_EQ(l[57][1], 105);
}

TEST(MouthOrder, AnOrderedMouthIsLeftAsItIs) {
  const Landmarks open = mouth(90, 100, 110, 120);
  Landmarks l = open;
  const MouthOrderReport report = keep_mouth_order(l);
  EXPECT_EQ(report.crossed_px, 0);
  EXPECT_EQ(report.moved_points, 0);
  EXPECT_EQ(l, open);
}

}  // namespace
}  // namespace p3d::translation
