#include "pipeline/portrait/portrait_bust.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/timing.h"
#include "pipeline/matting/person_matte.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/mesh.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"

namespace p3d::portrait {
namespace {

using core::seconds_since;
using Clock = std::chrono::steady_clock;

// The face model's size in model.glb (exporter::GlbOptions::face_size_m).
constexpr double kFaceSizeM = 0.2;
// How far (a share of the face's width) the face's depth difference to the inflated profile
// is spread into the rest.
constexpr double kShiftSpread = 0.08;

void require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, message);
}

// The person as one solid region: the matte's foreground and the face, small gaps closed,
// holes filled, the largest piece kept.
cv::Mat person_region(const cv::Mat& matte, const cv::Mat& face_mask) {
  cv::Mat region = (matte >= 0.5f) | (face_mask >= 0.5f);
  cv::morphologyEx(region, region, cv::MORPH_CLOSE,
                   cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(7, 7)));
  // Holes: what a flood from the border does not reach.
  cv::Mat outside;
  cv::copyMakeBorder(region, outside, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::floodFill(outside, cv::Point(0, 0), cv::Scalar(255));
  region |= ~outside(cv::Rect(1, 1, region.cols, region.rows));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(region, labels, stats, centroids, 8, CV_32S);
  int largest = 0;
  for (int i = 1; i < n; ++i) {
    if (largest == 0 ||
        stats.at<int>(i, cv::CC_STAT_AREA) > stats.at<int>(largest, cv::CC_STAT_AREA))
      largest = i;
  }
  return largest > 0 ? cv::Mat(labels == largest) : cv::Mat::zeros(region.size(), CV_8U);
}

// Mean colour difference to the right and lower neighbours, per pixel (8-bit levels).
cv::Mat colour_steps(const cv::Mat& bgr) {
  cv::Mat f;
  bgr.convertTo(f, CV_32FC3);
  cv::Mat steps = cv::Mat::zeros(bgr.size(), CV_32F);
  for (int y = 0; y + 1 < f.rows; ++y) {
    for (int x = 0; x + 1 < f.cols; ++x) {
      const cv::Vec3f c = f.at<cv::Vec3f>(y, x);
      const cv::Vec3f dx = f.at<cv::Vec3f>(y, x + 1) - c, dy = f.at<cv::Vec3f>(y + 1, x) - c;
      steps.at<float>(y, x) =
          static_cast<float>((std::abs(dx[0]) + std::abs(dx[1]) + std::abs(dx[2]) +
                              std::abs(dy[0]) + std::abs(dy[1]) + std::abs(dy[2])) /
                             6.0);
    }
  }
  return steps;
}

double coverage_sum(const render::Mesh& mesh, const render::Camera& camera) {
  return cv::sum(render::render(mesh, camera).coverage)[0];
}

// The outline's vertices moved out onto the region's edge: grid vertices lie up to a cell inside
// it, so the bust's silhouette was a staircase of grid_step pixels. Each vertex on a boundary
// edge (one triangle) moves along the outward normal of the blurred region to where it crosses
// one half, at most a cell. Its texture coordinate follows; its depth stays, since the inflated
// profile drops to the outline's depth within the last pixel and would stand a wall there.
// Returns the mean distance the outline's vertices were inside the edge (portrait pixels).
double snap_outline(const std::vector<Eigen::Vector3i>& triangles, const cv::Mat& region, int step,
                    std::vector<Eigen::Vector3d>& points, std::vector<Eigen::Vector2d>& uvs) {
  render::Faces faces(static_cast<Eigen::Index>(triangles.size()), 3);
  for (size_t f = 0; f < triangles.size(); ++f) {
    faces.row(static_cast<Eigen::Index>(f)) = triangles[f].transpose();
  }
  std::vector<bool> outline(points.size(), false);
  for (const int v : render::boundary_vertices(faces, static_cast<Eigen::Index>(points.size()))) {
    outline[v] = true;
  }
  cv::Mat soft, gx, gy;
  region.convertTo(soft, CV_32F, 1.0 / 255.0);
  cv::GaussianBlur(soft, soft, cv::Size(), 1.0);
  cv::Sobel(soft, gx, CV_32F, 1, 0);
  cv::Sobel(soft, gy, CV_32F, 0, 1);
  const auto sample = [](const cv::Mat& m, double x, double y) {
    cv::Mat value;  // bilinear, the border replicated
    cv::getRectSubPix(m, cv::Size(1, 1), cv::Point2f(static_cast<float>(x), static_cast<float>(y)),
                      value);
    return static_cast<double>(value.at<float>(0, 0));
  };
  const int width = region.cols, height = region.rows;
  double moved = 0;
  int count = 0;
  for (size_t v = 0; v < points.size(); ++v) {
    if (!outline[v]) continue;
    const double x = points[v].x(), y = points[v].y();
    Eigen::Vector2d n(-sample(gx, x, y), -sample(gy, x, y));
    if (n.norm() < 1e-6) continue;  // deep inside or on a thin sliver: no edge direction
    n.normalize();
    constexpr double kStepPx = 0.25;
    double t = -1;
    for (double s = 0; s <= step; s += kStepPx) {
      if (sample(soft, x + s * n.x(), y + s * n.y()) < 0.5) {
        t = std::max(0.0, s - kStepPx / 2);
        break;
      }
    }
    if (t < 0) continue;  // no edge within a cell (the frame's border)
    const double nx = std::clamp(x + t * n.x(), 0.0, width - 1.0);
    const double ny = std::clamp(y + t * n.y(), 0.0, height - 1.0);
    points[v].x() = nx;
    points[v].y() = ny;
    uvs[v] = Eigen::Vector2d((nx + 0.5) / width, (ny + 0.5) / height);
    moved += t;
    ++count;
  }
  return count ? moved / count : 0.0;
}

}  // namespace

BustResult build_bust(const PortraitResult& portrait, const geometry::GeometryResult& geo,
                      const BustOptions& options) {
  require(!portrait.warp.map.empty(), "bust: the portrait has no warp (the baseline has no bust)");
  require(options.grid_step >= 1 && options.inflation > 0, "bust: bad options");
  const cv::Mat& picture = portrait.image;
  const int width = picture.cols, height = picture.rows;
  BustResult bust;
  bust.texture = picture;

  // The matte of the photo at the portrait's scale, carried through the portrait's warp.
  auto start = Clock::now();
  cv::remap(matting::person_matte(portrait.photo), bust.matte, portrait.warp.map, cv::noArray(),
            cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  bust.matte_seconds = seconds_since(start);

  start = Clock::now();
  const cv::Mat region = person_region(bust.matte, portrait.face_mask);
  bust.person_fraction = static_cast<double>(cv::countNonZero(region)) / (width * height);
  require(bust.person_fraction >= options.min_person, "bust: the matte found no person (" +
                                                          std::to_string(bust.person_fraction) +
                                                          " of the picture)");

  // Depth: the face mesh's own where the face is; elsewhere the silhouette inflated, a round
  // profile over the distance to the outline, shifted to meet the face across its outline.
  const cv::Mat& face_depth = portrait.face_depth;
  cv::Mat distance;
  cv::distanceTransform(region, distance, cv::DIST_L2, 5);
  double radius = 0;
  cv::minMaxLoc(distance, nullptr, &radius);
  const auto inflated = [&](int x, int y) {
    const double d = distance.at<float>(y, x);
    return -options.inflation * std::sqrt(std::max(0.0, d * (2 * radius - d)));
  };
  // The rest is shifted to meet the face along its whole outline, not by one offset: the
  // face's depth along its rim varies (forehead, cheeks, jaw) where the inflated profile is
  // smooth, and one median offset left steps of up to 28 px between vertices 4 px apart
  // (Grace Hopper x Picasso). The shift is the rim band's depth difference, spread outwards by
  // a normalised Gaussian; far from the face it tends to the band's median.
  const double face_width =
      portrait.face_mesh.vertices.col(0).maxCoeff() - portrait.face_mesh.vertices.col(0).minCoeff();
  cv::Mat difference = cv::Mat::zeros(picture.size(), CV_32F);
  cv::Mat band = cv::Mat::zeros(picture.size(), CV_32F);
  std::vector<double> differences;
  for (int y = 0; y < height; ++y) {
    for (int x = 0; x < width; ++x) {
      const float a = portrait.face_mask.at<float>(y, x), z = face_depth.at<float>(y, x);
      if (portrait.face_coverage.at<float>(y, x) > 0.5f && a < 0.95f && std::isfinite(z)) {
        difference.at<float>(y, x) = static_cast<float>(z - inflated(x, y));
        band.at<float>(y, x) = 1;
        differences.push_back(difference.at<float>(y, x));
      }
    }
  }
  double median = 0;
  if (!differences.empty()) {
    std::nth_element(differences.begin(), differences.begin() + differences.size() / 2,
                     differences.end());
    median = differences[differences.size() / 2];
  }
  const double sigma = std::max(1.0, kShiftSpread * face_width);
  cv::Mat spread_difference, spread_band;
  cv::GaussianBlur(difference, spread_difference, cv::Size(), sigma);
  cv::GaussianBlur(band, spread_band, cv::Size(), sigma);
  const auto depth = [&](int x, int y) {
    constexpr double kPrior = 1e-3;  // weight of the median where the band's spread is thin
    const double shift = (spread_difference.at<float>(y, x) + kPrior * median) /
                         (spread_band.at<float>(y, x) + kPrior);
    const double rest = inflated(x, y) + shift;
    const float z = face_depth.at<float>(y, x);
    const double a = std::isfinite(z) ? portrait.face_mask.at<float>(y, x) : 0.0;
    return a * (std::isfinite(z) ? z : 0.0) + (1 - a) * rest;
  };

  // One grid of vertices over the region (two triangles a cell, one where a corner is outside).
  const int step = options.grid_step;
  const int gw = (width - 1) / step + 1, gh = (height - 1) / step + 1;
  std::vector<int> index(static_cast<size_t>(gw) * gh, -1);
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Vector2d> uvs;
  for (int j = 0; j < gh; ++j) {
    for (int i = 0; i < gw; ++i) {
      const int x = std::min(i * step, width - 1), y = std::min(j * step, height - 1);
      if (!region.at<uint8_t>(y, x)) continue;
      index[static_cast<size_t>(j) * gw + i] = static_cast<int>(points.size());
      points.emplace_back(x, y, depth(x, y));
      uvs.emplace_back((x + 0.5) / width, (y + 0.5) / height);
    }
  }
  std::vector<Eigen::Vector3i> triangles;
  const auto at = [&](int i, int j) { return index[static_cast<size_t>(j) * gw + i]; };
  for (int j = 0; j + 1 < gh; ++j) {
    for (int i = 0; i + 1 < gw; ++i) {
      // Corners a b / c d; faces wind towards the camera (mesh.h).
      const int a = at(i, j), b = at(i + 1, j), c = at(i, j + 1), d = at(i + 1, j + 1);
      if (a >= 0 && b >= 0 && c >= 0 && d >= 0) {
        triangles.emplace_back(a, c, b);
        triangles.emplace_back(b, c, d);
      } else if (a >= 0 && b >= 0 && c >= 0) {
        triangles.emplace_back(a, c, b);
      } else if (b >= 0 && c >= 0 && d >= 0) {
        triangles.emplace_back(b, c, d);
      } else if (a >= 0 && c >= 0 && d >= 0) {
        triangles.emplace_back(a, c, d);
      } else if (a >= 0 && b >= 0 && d >= 0) {
        triangles.emplace_back(a, d, b);
      }
    }
  }
  require(!triangles.empty(), "bust: the person is too small for a mesh");
  bust.outline_offset_px = snap_outline(triangles, region, step, points, uvs);
  // Vertices that no face uses are left out.
  std::vector<int> used(points.size(), -1);
  for (const auto& t : triangles) {
    for (int k = 0; k < 3; ++k) used[t[k]] = 0;
  }
  render::Vertices photo_frame;
  int kept = 0;
  for (size_t v = 0; v < points.size(); ++v) {
    if (used[v] == 0) used[v] = kept++;
  }
  photo_frame.resize(kept, 3);
  bust.mesh.uv.resize(kept, 2);
  for (size_t v = 0; v < points.size(); ++v) {
    if (used[v] < 0) continue;
    photo_frame.row(used[v]) = points[v].transpose() / portrait.scale;  // the photo's pixels
    bust.mesh.uv.row(used[v]) = uvs[v].transpose();
  }
  bust.mesh.faces.resize(static_cast<Eigen::Index>(triangles.size()), 3);
  for (size_t f = 0; f < triangles.size(); ++f) {
    bust.mesh.faces.row(static_cast<Eigen::Index>(f)) << used[triangles[f][0]],
        used[triangles[f][1]], used[triangles[f][2]];
  }
  // Into the canonical head frame, as the face model is.
  bust.mesh.vertices = geometry::photo_to_canonical(geo, photo_frame);
  render::validate_mesh(bust.mesh);

  // Measures: the frontal area against the face's, the seam's colour and depth steps.
  const render::Camera frontal = render::orbit_camera(bust.mesh, 0, 0, 256, 256);
  bust.coverage_ratio =
      coverage_sum(bust.mesh, frontal) / std::max(1.0, coverage_sum(geo.mesh, frontal));
  const cv::Mat steps = colour_steps(picture);
  const cv::Mat seam = (portrait.face_mask > 0.4f) & (portrait.face_mask < 0.6f) & region;
  cv::Mat near_seam, far_seam;
  cv::dilate(seam, far_seam, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(33, 33)));
  cv::dilate(seam, near_seam, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(13, 13)));
  const cv::Mat nearby = far_seam & ~near_seam & region;
  if (cv::countNonZero(seam) > 0 && cv::countNonZero(nearby) > 0) {
    bust.seam_step = cv::mean(steps, seam)[0];
    bust.nearby_step = cv::mean(steps, nearby)[0];
  }
  // Depth steps between neighbouring vertices: on the seam, and inside the face for scale (the
  // face's own sides turn away from the view and are steep too).
  for (int j = 0; j + 1 < gh; ++j) {
    for (int i = 0; i + 1 < gw; ++i) {
      const int x = std::min(i * step, width - 1), y = std::min(j * step, height - 1);
      const float a = portrait.face_mask.at<float>(y, x);
      if (at(i, j) < 0) continue;
      double& largest = a > 0.05f && a < 0.95f ? bust.seam_depth_step
                        : a >= 0.95f           ? bust.face_depth_step
                                               : bust.rest_depth_step;
      for (const auto& [di, dj] : {std::pair{1, 0}, std::pair{0, 1}}) {
        if (at(i + di, j + dj) < 0) continue;
        largest =
            std::max(largest, std::abs(points[at(i, j)].z() - points[at(i + di, j + dj)].z()));
      }
    }
  }
  // model.glb's scale: the face 0.2 m on its larger side, the bust in proportion.
  const auto extent = [](const render::Vertices& v) {
    return std::max(v.col(0).maxCoeff() - v.col(0).minCoeff(),
                    v.col(1).maxCoeff() - v.col(1).minCoeff());
  };
  bust.size_m = kFaceSizeM * extent(bust.mesh.vertices) / std::max(1e-9, extent(geo.mesh.vertices));
  bust.mesh_seconds = seconds_since(start);
  return bust;
}

nlohmann::json bust_summary(const BustResult& b) {
  return {{"vertices", b.mesh.vertices.rows()},
          {"faces", b.mesh.faces.rows()},
          {"person_fraction", b.person_fraction},
          {"coverage_ratio", b.coverage_ratio},
          {"seam_colour_step", b.seam_step},
          {"nearby_colour_step", b.nearby_step},
          {"seam_depth_step_px", b.seam_depth_step},
          {"face_depth_step_px", b.face_depth_step},
          {"rest_depth_step_px", b.rest_depth_step},
          {"outline_offset_px", b.outline_offset_px},
          {"size_m", b.size_m},
          {"seconds", {{"matte", b.matte_seconds}, {"mesh", b.mesh_seconds}}}};
}

}  // namespace p3d::portrait
