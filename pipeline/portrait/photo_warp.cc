#include "pipeline/portrait/photo_warp.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Dense>
#include <opencv2/imgproc.hpp>

#include "proto/error.h"

namespace p3d::portrait {
namespace {

// Border anchors per side, and the margin inside the border within which moving points are
// dropped (a point that moves right beside a fixed one folds the image between them).
constexpr int kBorderAnchors = 12;
constexpr double kMarginFraction = 0.02;
// The spline is evaluated on a grid of this step (pixels) and interpolated between: the
// displacement is smooth at that scale, and the whole image at full size would cost seconds.
constexpr int kGridStep = 4;
// Strengths tried, strongest first, and the smallest Jacobian determinant accepted: a cell
// shrunk below a quarter of its area reads as a smear.
constexpr double kStrengths[] = {1.0, 0.85, 0.7, 0.55, 0.4, 0.25, 0.1, 0.0};
constexpr double kMinJacobian = 0.25;
// Ridges on the spline's kernel (coordinates in units of the long side), tried smallest first:
// the deformed mesh's rim can cross itself where the jaw is pulled onto the silhouette, and an
// interpolating spline then folds beside it (3dps_00059 x Vermeer: Jacobian -8.8 at 1e-8,
// +0.63 at 1e-4, the rim's points then within a few pixels of their targets).
constexpr double kRidges[] = {1e-8, 1e-6, 1e-5, 1e-4, 1e-3};

double kernel(double dx, double dy) {
  const double r2 = dx * dx + dy * dy;
  return r2 > 0 ? r2 * std::log(r2) : 0.0;
}

// A thin-plate spline R^2 -> R^2 through (centre_i -> value_i), in coordinates scaled by 1/unit.
class ThinPlateSpline {
 public:
  ThinPlateSpline(const std::vector<cv::Point2d>& centres, const std::vector<cv::Point2d>& values,
                  double unit, double ridge)
      : unit_(unit) {
    const int n = static_cast<int>(centres.size());
    centres_.resize(n, 2);
    for (int i = 0; i < n; ++i) centres_.row(i) << centres[i].x / unit, centres[i].y / unit;
    Eigen::MatrixXd system = Eigen::MatrixXd::Zero(n + 3, n + 3);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n + 3, 2);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) {
        system(i, j) = kernel(centres_(i, 0) - centres_(j, 0), centres_(i, 1) - centres_(j, 1));
      }
      system(i, i) += ridge;
      system(i, n) = system(n, i) = 1;
      system(i, n + 1) = system(n + 1, i) = centres_(i, 0);
      system(i, n + 2) = system(n + 2, i) = centres_(i, 1);
      rhs.row(i) << values[i].x / unit, values[i].y / unit;
    }
    coefficients_ = system.partialPivLu().solve(rhs);
  }

  cv::Point2d operator()(double x, double y) const {
    x /= unit_;
    y /= unit_;
    const Eigen::Index n = centres_.rows();
    double fx = coefficients_(n, 0) + coefficients_(n + 1, 0) * x + coefficients_(n + 2, 0) * y;
    double fy = coefficients_(n, 1) + coefficients_(n + 1, 1) * x + coefficients_(n + 2, 1) * y;
    for (Eigen::Index i = 0; i < n; ++i) {
      const double k = kernel(x - centres_(i, 0), y - centres_(i, 1));
      fx += coefficients_(i, 0) * k;
      fy += coefficients_(i, 1) * k;
    }
    return {fx * unit_, fy * unit_};
  }

 private:
  double unit_;
  Eigen::Matrix<double, Eigen::Dynamic, 2> centres_;
  Eigen::Matrix<double, Eigen::Dynamic, 2> coefficients_;
};

}  // namespace

PhotoWarp warp_photo(const cv::Mat& photo, const std::vector<cv::Point2d>& from,
                     const std::vector<cv::Point2d>& to, const cv::Mat& hidden) {
  if (photo.empty() || photo.depth() != CV_8U) {
    throw Error(ErrorCode::kInvalidArgument, "photo warp: expected an 8-bit image");
  }
  if (from.size() != to.size()) {
    throw Error(ErrorCode::kInvalidArgument, "photo warp: point lists differ in length");
  }
  const int width = photo.cols, height = photo.rows;
  if (!hidden.empty() && (hidden.type() != CV_8U || hidden.size() != photo.size())) {
    throw Error(ErrorCode::kInvalidArgument, "photo warp: the hidden mask must be CV_8U, as big");
  }
  const double unit = std::max(width, height);
  const double margin = kMarginFraction * unit;
  const auto inside = [&](const cv::Point2d& p) {
    return std::isfinite(p.x) && std::isfinite(p.y) && p.x >= margin && p.y >= margin &&
           p.x <= width - 1 - margin && p.y <= height - 1 - margin;
  };
  // The spline maps an output position to the photo position it shows: centres are `to`.
  std::vector<cv::Point2d> centres, values;
  for (size_t i = 0; i < from.size(); ++i) {
    if (!inside(from[i]) || !inside(to[i])) continue;
    centres.push_back(to[i]);
    values.push_back(from[i]);
  }
  if (centres.size() < 3) {
    throw Error(ErrorCode::kInvalidArgument, "photo warp: fewer than 3 points inside the image");
  }
  for (int k = 0; k < kBorderAnchors; ++k) {
    const double t = static_cast<double>(k) / kBorderAnchors;
    for (const cv::Point2d& p :
         {cv::Point2d(t * (width - 1), 0), cv::Point2d(width - 1, t * (height - 1)),
          cv::Point2d((1 - t) * (width - 1), height - 1), cv::Point2d(0, (1 - t) * (height - 1))}) {
      centres.push_back(p);
      values.push_back(p);
    }
  }

  // The displacement on the grid (points at multiples of the step, the last row and column
  // past the image), and the determinant of the map's Jacobian per cell at a strength.
  const int gw = (width - 1) / kGridStep + 2, gh = (height - 1) / kGridStep + 2;
  cv::Mat grid(gh, gw, CV_64FC2);
  const auto fill_grid = [&](const ThinPlateSpline& spline) {
    for (int j = 0; j < gh; ++j) {
      for (int i = 0; i < gw; ++i) {
        const double x = i * kGridStep, y = j * kGridStep;
        const cv::Point2d f = spline(x, y);
        grid.at<cv::Vec2d>(j, i) = {f.x - x, f.y - y};
      }
    }
  };
  const auto min_jacobian = [&](double s) {
    double lowest = 1e30;
    for (int j = 0; j + 1 < gh; ++j) {
      for (int i = 0; i + 1 < gw; ++i) {
        const int x = std::min(width - 1, i * kGridStep + kGridStep / 2);
        const int y = std::min(height - 1, j * kGridStep + kGridStep / 2);
        if (!hidden.empty() && hidden.at<uint8_t>(y, x)) continue;
        const cv::Vec2d d = grid.at<cv::Vec2d>(j, i);
        const cv::Vec2d dx = (grid.at<cv::Vec2d>(j, i + 1) - d) / kGridStep;
        const cv::Vec2d dy = (grid.at<cv::Vec2d>(j + 1, i) - d) / kGridStep;
        lowest = std::min(lowest, (1 + s * dx[0]) * (1 + s * dy[1]) - s * dx[1] * s * dy[0]);
      }
    }
    return lowest;
  };
  PhotoWarp warp;
  warp.control_points = static_cast<int>(centres.size());
  // The smallest ridge that does not fold; else the largest, weakened until it does not.
  for (const double ridge : kRidges) {
    const ThinPlateSpline spline(centres, values, unit, ridge);
    fill_grid(spline);
    warp.ridge = ridge;
    warp.min_jacobian = min_jacobian(1.0);
    warp.control_error_px = 0;
    for (size_t i = 0; i < centres.size(); ++i) {
      const cv::Point2d f = spline(centres[i].x, centres[i].y);
      warp.control_error_px =
          std::max(warp.control_error_px, std::hypot(f.x - values[i].x, f.y - values[i].y));
    }
    if (warp.min_jacobian >= kMinJacobian) break;
  }
  for (const double s : kStrengths) {
    warp.strength = s;
    warp.min_jacobian = min_jacobian(s);
    if (warp.min_jacobian >= kMinJacobian) break;
  }

  warp.map.create(height, width, CV_32FC2);
  for (int y = 0; y < height; ++y) {
    const double gy = static_cast<double>(y) / kGridStep;
    const int j = static_cast<int>(gy);
    const double ty = gy - j;
    for (int x = 0; x < width; ++x) {
      const double gx = static_cast<double>(x) / kGridStep;
      const int i = static_cast<int>(gx);
      const double tx = gx - i;
      const cv::Vec2d d =
          (1 - ty) * ((1 - tx) * grid.at<cv::Vec2d>(j, i) + tx * grid.at<cv::Vec2d>(j, i + 1)) +
          ty * ((1 - tx) * grid.at<cv::Vec2d>(j + 1, i) + tx * grid.at<cv::Vec2d>(j + 1, i + 1));
      warp.max_shift_px = std::max(warp.max_shift_px, warp.strength * std::hypot(d[0], d[1]));
      warp.map.at<cv::Vec2f>(y, x) = {static_cast<float>(x + warp.strength * d[0]),
                                      static_cast<float>(y + warp.strength * d[1])};
    }
  }
  cv::remap(photo, warp.image, warp.map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  return warp;
}

}  // namespace p3d::portrait
