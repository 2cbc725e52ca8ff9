#pragma once
// A translated mouth keeps the order of its lips. Both translations add the artwork's offset
// from the mean face to the photo's landmarks, and the mean face's mouth is slightly open: an
// artwork with a closed mouth then pushes the photo's inner lips past each other (the upper
// below the lower, up to 26 px on a 512 px face for 30 of 45 dev pairs). The deformed mesh
// folds there, and a reenacted mouth must first uncross before it shows any opening.
//
// In the face's upright frame (y down), column by column across the mouth (iBUG 50-61-67-58,
// 51-62-66-57, 52-63-65-56): inner lips that crossed meet at their mean height, and an outer lip
// edge beyond the inner lips it bounds is moved onto them. Other points are left as they are.

#include "pipeline/translation/landmark_translator.h"

namespace p3d::translation {

struct MouthOrderReport {
  double crossed_px = 0;  // the largest inner-lip crossing found (0 when none)
  int moved_points = 0;
};

MouthOrderReport keep_mouth_order(Landmarks& landmarks);

}  // namespace p3d::translation
