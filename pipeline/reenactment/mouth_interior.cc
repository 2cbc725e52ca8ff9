#include "pipeline/reenactment/mouth_interior.h"

#include <algorithm>
#include <cmath>
#include <map>

#include "pipeline/geometry/face_topology.h"
#include "proto/error.h"

namespace p3d::reenactment {
namespace {

// The face mesh's inner lip contour, corner (78) to corner (308), along the upper lip and along
// the lower lip: the outline of the mouth fill.
const std::vector<int> kUpperInnerLip = {78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308};
const std::vector<int> kLowerInnerLip = {78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308};

// The patch, in texture coordinates: the top-left corner, outside the face chart's ellipse.
constexpr double kPatchWidth = 0.125, kPatchHeight = 0.0625;
constexpr double kTeeth = 0.5;  // share of the gap below the upper lip that shows teeth

// The v of a lip contour (in the layout) at u, linear between its points.
double contour_v(const render::TexCoords& uv, const std::vector<int>& contour, double u) {
  for (size_t i = 0; i + 1 < contour.size(); ++i) {
    const double u0 = uv(contour[i], 0), u1 = uv(contour[i + 1], 0);
    if (u0 != u1 && (u - u0) * (u - u1) <= 0) {
      const double w = (u - u0) / (u1 - u0);
      return (1 - w) * uv(contour[i], 1) + w * uv(contour[i + 1], 1);
    }
  }
  const bool before = std::abs(u - uv(contour.front(), 0)) < std::abs(u - uv(contour.back(), 0));
  return uv(before ? contour.front() : contour.back(), 1);
}

}  // namespace

render::Vertices MouthInterior::extend(const render::Vertices& rows) const {
  render::Vertices out(rows.rows() + static_cast<Eigen::Index>(copied.size()), rows.cols());
  out.topRows(rows.rows()) = rows;
  for (size_t i = 0; i < copied.size(); ++i) {
    out.row(rows.rows() + static_cast<Eigen::Index>(i)) = rows.row(copied[i]);
  }
  return out;
}

MouthInterior add_mouth_interior(const render::Mesh& mesh) {
  static const geometry::FaceTopology topology = geometry::load_face_topology();
  const Eigen::Index coarse = topology.faces.rows();
  if (mesh.faces.rows() % coarse != 0 || mesh.vertices.rows() < geometry::kFaceMeshPoints) {
    throw Error(ErrorCode::kInvalidArgument,
                "mouth interior: the mesh is not the face mesh or one subdivided from it");
  }
  // Subdivision splits face f into faces f * per ... f * per + per - 1, so the fill stays last.
  const Eigen::Index per = mesh.faces.rows() / coarse;
  const Eigen::Index first_fill = per * (coarse - topology.mouth_fill.rows());

  MouthInterior out;
  out.mesh = mesh;
  const auto n = static_cast<int>(mesh.vertices.rows());
  std::map<int, int> copy_of;
  for (Eigen::Index f = first_fill; f < mesh.faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.faces(f, k);
      auto found = copy_of.find(v);
      if (found == copy_of.end()) {
        found = copy_of.emplace(v, n + static_cast<int>(out.copied.size())).first;
        out.copied.push_back(v);
      }
      out.mesh.faces(f, k) = found->second;
    }
  }
  out.mesh.vertices = out.extend(mesh.vertices);

  // Where each copy sits in the mouth: s from corner to corner, t from the upper lip (0) to the
  // lower lip (1), read off the layout, where the fill is a thin sliver between the contours.
  const render::TexCoords& uv = mesh.uv;
  const double u_left = uv(kUpperInnerLip.front(), 0), u_right = uv(kUpperInnerLip.back(), 0);
  render::TexCoords added(static_cast<Eigen::Index>(out.copied.size()), 2);
  for (size_t i = 0; i < out.copied.size(); ++i) {
    const int v = out.copied[i];
    const double u = uv(v, 0);
    const double s = std::clamp((u - u_left) / (u_right - u_left), 0.0, 1.0);
    const double upper = contour_v(uv, kUpperInnerLip, u), lower = contour_v(uv, kLowerInnerLip, u);
    double t = 0.5;  // the corners, where the contours meet
    if (std::abs(lower - upper) > 1e-9)
      t = std::clamp((uv(v, 1) - upper) / (lower - upper), 0.0, 1.0);
    // Kept off the patch's edge, where bilinear lookup would reach the texels beside it.
    added(static_cast<Eigen::Index>(i), 0) = (0.05 + 0.9 * s) * kPatchWidth;
    added(static_cast<Eigen::Index>(i), 1) = (0.05 + 0.9 * t) * kPatchHeight;
  }
  out.mesh.uv.conservativeResize(out.mesh.vertices.rows(), 2);
  out.mesh.uv.bottomRows(added.rows()) = added;
  return out;
}

cv::Mat paint_mouth_interior(const cv::Mat& texture) {
  if (texture.empty() || texture.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "mouth interior: the texture must be 8-bit BGR");
  }
  cv::Mat out = texture.clone();
  const int width = std::max(2, static_cast<int>(std::lround(kPatchWidth * texture.cols)));
  const int height = std::max(2, static_cast<int>(std::lround(kPatchHeight * texture.rows)));
  const cv::Vec3d teeth(196, 206, 214), throat(12, 12, 14);  // BGR: ivory, near black
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const double s = ((x + 0.5) / width - 0.05) / 0.9, t = ((y + 0.5) / height - 0.05) / 0.9;
      // Teeth down to kTeeth of the gap with a soft lower edge, in shadow towards the corners.
      const double corner = std::clamp(std::min(s, 1 - s) / 0.2, 0.0, 1.0);
      const double w = std::clamp((kTeeth - t) / 0.08 + 0.5, 0.0, 1.0) * corner;
      const cv::Vec3d c = w * teeth + (1 - w) * throat;
      out.at<cv::Vec3b>(y, x) =
          cv::Vec3b(cv::saturate_cast<uchar>(c[0]), cv::saturate_cast<uchar>(c[1]),
                    cv::saturate_cast<uchar>(c[2]));
    }
  }
  return out;
}

}  // namespace p3d::reenactment
