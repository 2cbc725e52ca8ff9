#include "pipeline/geometry/canonical_texture.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "pipeline/geometry/face_topology.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"

namespace p3d::geometry {

cv::Mat pull_push_fill(const cv::Mat& image, const cv::Mat& weight) {
  CV_Assert(image.type() == CV_32FC3 && weight.type() == CV_32F && image.size() == weight.size());
  // Pull: premultiplied colour and weight, halved until one pixel is left.
  std::vector<cv::Mat> colours{image.clone()}, weights{weight.clone()};
  while (colours.back().cols > 1 || colours.back().rows > 1) {
    const cv::Mat& c = colours.back();
    const cv::Mat& w = weights.back();
    const cv::Size half((c.cols + 1) / 2, (c.rows + 1) / 2);
    cv::Mat w3, premultiplied, c_small, w_small;
    cv::merge(std::vector<cv::Mat>{w, w, w}, w3);
    cv::resize(c.mul(w3), premultiplied, half, 0, 0, cv::INTER_AREA);
    cv::resize(w, w_small, half, 0, 0, cv::INTER_AREA);
    cv::Mat w_small3, safe;
    cv::max(w_small, 1e-12, safe);
    cv::merge(std::vector<cv::Mat>{safe, safe, safe}, w_small3);
    cv::divide(premultiplied, w_small3, c_small);
    // A coarse pixel counts as known as soon as a quarter of its area was.
    w_small = cv::min(w_small * 4.0, 1.0);
    colours.push_back(c_small);
    weights.push_back(w_small);
  }
  // Push: each level keeps what it knows and takes the rest from the level above.
  for (int level = static_cast<int>(colours.size()) - 2; level >= 0; --level) {
    cv::Mat up;
    cv::resize(colours[level + 1], up, colours[level].size(), 0, 0, cv::INTER_LINEAR);
    cv::Mat w3;
    cv::merge(std::vector<cv::Mat>{weights[level], weights[level], weights[level]}, w3);
    colours[level] = colours[level].mul(w3) + up.mul(cv::Scalar::all(1.0) - w3);
  }
  return colours[0];
}

MirrorBlend mirror_blend(double own, double mirror, double min_facing, double full_facing) {
  const auto ramp = [](double t) {  // smoothstep over [0, 1]
    t = std::clamp(t, 0.0, 1.0);
    return t * t * (3 - 2 * t);
  };
  const double span = std::max(1e-6, full_facing - min_facing);
  const auto trust = [&](double cosine) {
    return cosine > 0 ? ramp((cosine - min_facing) / span) : 0.0;
  };
  // The mirror counts only where the photo sees it better, fading in over a cosine margin of
  // 0.2, so a frontal face's two sides do not blur into each other.
  MirrorBlend blend;
  blend.own = trust(own);
  blend.mirror = (1 - blend.own) * trust(mirror) * ramp((mirror - own) / 0.2);
  if (blend.own + blend.mirror <= 0 && own > 0) blend.own = 1;  // grazing on both sides: as seen
  return blend;
}

CanonicalTexture project_texture(const render::Mesh& mesh, const cv::Mat& photo,
                                 const TextureOptions& options) {
  render::validate_mesh(mesh);
  if (photo.empty() || photo.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "canonical texture: photo must be 8-bit BGR");
  }
  if (options.size < 16 || options.size > 8192) {
    throw Error(ErrorCode::kInvalidArgument, "canonical texture: size must be in [16, 8192]");
  }
  const int size = options.size;
  const render::Vertices& v = mesh.vertices;
  const double extent = (v.colwise().maxCoeff() - v.colwise().minCoeff()).maxCoeff();
  const double tolerance = options.depth_tolerance * extent;

  // What the photo sees: its depth buffer (the photo's camera is the identity).
  const render::SampleBuffers photo_view = render::rasterize(v, mesh.faces, photo.cols, photo.rows);
  // Which surface point each texel holds: the mesh drawn in UV space, texel centres at
  // (i + 0.5) / size.
  render::Vertices uv_screen(v.rows(), 3);
  uv_screen.col(0) = mesh.uv.col(0) * size - Eigen::VectorXd::Constant(v.rows(), 0.5);
  uv_screen.col(1) = mesh.uv.col(1) * size - Eigen::VectorXd::Constant(v.rows(), 0.5);
  uv_screen.col(2).setZero();
  const render::SampleBuffers chart = render::rasterize(uv_screen, mesh.faces, size, size);
  const render::Vertices normals = render::vertex_normals(mesh);

  cv::Mat map_x(size, size, CV_32F, cv::Scalar(-1)), map_y(size, size, CV_32F, cv::Scalar(-1));
  cv::Mat covered(size, size, CV_8U, cv::Scalar(0));
  cv::Mat facing(size, size, CV_32F, cv::Scalar(0));  // 0 where the photo does not see it
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const int f = chart.triangle.at<int>(y, x);
      if (f < 0) continue;
      covered.at<uint8_t>(y, x) = 1;
      const cv::Vec2f b = chart.barycentric.at<cv::Vec2f>(y, x);
      const double wa = 1.0 - b[0] - b[1];
      const int ia = mesh.faces(f, 0), ib = mesh.faces(f, 1), ic = mesh.faces(f, 2);
      const Eigen::Vector3d p = wa * v.row(ia) + b[0] * v.row(ib) + b[1] * v.row(ic);
      const Eigen::Vector3d n =
          wa * normals.row(ia) + b[0] * normals.row(ib) + b[1] * normals.row(ic);
      // The photo looks along +z: a surface faces it when its normal points to -z.
      const double cosine = n.norm() > 0 ? -n.z() / n.norm() : 0.0;
      if (cosine < options.min_facing) continue;
      const int px = static_cast<int>(std::lround(p.x())),
                py = static_cast<int>(std::lround(p.y()));
      if (px < 0 || py < 0 || px >= photo.cols || py >= photo.rows) continue;
      if (p.z() > photo_view.depth.at<float>(py, px) + tolerance) continue;
      facing.at<float>(y, x) = static_cast<float>(cosine);
      map_x.at<float>(y, x) = static_cast<float>(p.x());
      map_y.at<float>(y, x) = static_cast<float>(p.y());
    }
  }
  cv::Mat sampled;
  cv::remap(photo, sampled, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);

  CanonicalTexture out;
  out.source = cv::Mat(size, size, CV_8U, cv::Scalar(kTexelFilled));
  cv::Mat colour(size, size, CV_32FC3, cv::Scalar::all(0));
  cv::Mat weight(size, size, CV_32F, cv::Scalar(0));
  int n_covered = 0, n_photo = 0, n_mirror = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      if (!covered.at<uint8_t>(y, x)) continue;
      ++n_covered;
      const int mirror = size - 1 - x;
      const float own = facing.at<float>(y, x), other = facing.at<float>(y, mirror);
      if (own <= 0 && other <= 0) continue;
      const MirrorBlend blend = mirror_blend(own, other, options.min_facing, options.full_facing);
      const double w_own = blend.own, w_other = blend.mirror;
      if (w_own + w_other <= 0) continue;
      const cv::Vec3b a = sampled.at<cv::Vec3b>(y, x), m = sampled.at<cv::Vec3b>(y, mirror);
      const double sum = w_own + w_other;
      for (int k = 0; k < 3; ++k) {
        colour.at<cv::Vec3f>(y, x)[k] = static_cast<float>((w_own * a[k] + w_other * m[k]) / sum);
      }
      weight.at<float>(y, x) = 1.0f;
      const bool mostly_own = w_own >= w_other;
      out.source.at<uint8_t>(y, x) = mostly_own ? kTexelPhoto : kTexelMirrored;
      n_photo += mostly_own;
      n_mirror += !mostly_own;
    }
  }
  if (n_photo == 0) {
    throw Error(
        ErrorCode::kInvalidArgument,
        "canonical texture: the photo sees no part of the mesh (is it in the photo's frame?)");
  }
  cv::Mat depth;
  if (options.fill_rim) {
    depth = rim_depth(covered);
    const cv::Mat features = v.rows() >= kFaceMeshPoints
                                 ? feature_mask(mesh.uv.topRows(kFaceMeshPoints), size)
                                 : cv::Mat();
    out.rim = drop_non_skin_rim(colour, weight, depth, features, options.rim);
  }
  pull_push_fill(colour, weight).convertTo(out.texture, CV_8UC3);
  if (options.fill_rim) {
    out.rim.non_skin_after = non_skin_fraction(out.texture, depth, out.rim.skin, options.rim);
  }
  out.photo_fraction = n_covered ? static_cast<double>(n_photo) / n_covered : 0.0;
  out.mirrored_fraction = n_covered ? static_cast<double>(n_mirror) / n_covered : 0.0;
  return out;
}

}  // namespace p3d::geometry
