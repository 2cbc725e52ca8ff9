#pragma once
// The whole photo warped as the face's shape changed (paper section 6.4: the image "warped by
// the translated landmarks"): a thin-plate spline through control points that move (the face
// mesh's vertices, before -> after the deformation) and the image border, which stays, so hair,
// ears and neck follow the new outline smoothly while the frame keeps its place.

#include <vector>

#include <opencv2/core.hpp>

namespace p3d::portrait {

struct PhotoWarp {
  cv::Mat image;  // the warped photo: the input's size and type
  // CV_32FC2: the photo position each output pixel is taken from (cv::remap's map).
  cv::Mat map;
  // Share of the displacement applied: 1, or less when the whole one would fold the image
  // (a spline through points that crowd together can turn over between them).
  double strength = 1;
  double min_jacobian = 1;  // smallest determinant of the map's Jacobian as applied (> 0)
  double max_shift_px = 0;  // largest |map(p) - p|
  // The spline's ridge (0 would interpolate the points exactly) and how far, at strength 1, it
  // then leaves a control point from its target.
  double ridge = 0;
  double control_error_px = 0;
  int control_points = 0;  // the moving points and the border's
};

// `from` and `to`: the same points before and after (pixels of `photo`, which is 8-bit, any
// channels); at most a few thousand (the spline's system is dense). Points outside the image
// are ignored. `hidden`, when given, is CV_8U of the photo's size, non-zero where something
// else will cover the output (the head drawn in): a fold there is not seen, so it does not
// weaken the warp. Throws p3d::Error(kInvalidArgument) for an empty image, mismatched or
// fewer than 3 usable points, a mask of another size or type.
PhotoWarp warp_photo(const cv::Mat& photo, const std::vector<cv::Point2d>& from,
                     const std::vector<cv::Point2d>& to, const cv::Mat& hidden = {});

}  // namespace p3d::portrait
