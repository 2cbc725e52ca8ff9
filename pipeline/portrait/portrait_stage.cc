#include "pipeline/portrait/portrait_stage.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <utility>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/timing.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/mesh.h"
#include "pipeline/render/rasterizer.h"
#include "pipeline/scoring/descriptors.h"
#include "proto/error.h"

namespace p3d::portrait {
namespace {

using core::seconds_since;
using Clock = std::chrono::steady_clock;

// The head is feathered into the warped photo over this share of the face's width, inside
// its outline: the rim's texels are the least reliable of the texture (rim_fill.h). At 0.04 the
// stylized face stood out as a mask with an edge (Unsplash x Van Gogh). On the 12 dev pairs
// 0.06 left the bust's seam no steeper than the texture nearby on 10 (0.04: 8) and the
// picture's style no worse than plain 2D STROTSS on 6 (3); 0.08 gained one seam more but began
// to leave the shape behind where it changes most (README, "The whole portrait").
constexpr double kFeatherFraction = 0.06;

void require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, message);
}

// Vertices of the mesh's outer rim: its longest boundary loop (edges only one face has). The face
// mesh has no other loop today; one around an eye or the mouth opening would put lids or lips,
// close together and moving apart, among the control points and fold the warp.
std::vector<int> rim_vertices(const render::Faces& faces, Eigen::Index vertex_count) {
  // Loops as the components of the boundary edges' graph (union-find).
  std::vector<int> parent(static_cast<size_t>(vertex_count), -1);
  const auto root = [&](int v) {
    while (parent[v] != v) v = parent[v] = parent[parent[v]];
    return v;
  };
  for (const auto& [a, b] : render::boundary_edges(faces)) {
    for (const int v : {a, b}) {
      if (parent[v] < 0) parent[v] = v;
    }
    parent[root(a)] = root(b);
  }
  std::map<int, std::vector<int>> loops;
  for (Eigen::Index v = 0; v < vertex_count; ++v) {
    if (parent[v] >= 0) loops[root(static_cast<int>(v))].push_back(static_cast<int>(v));
  }
  std::vector<int> longest;
  for (auto& [r, loop] : loops) {
    if (loop.size() > longest.size()) longest = std::move(loop);
  }
  return longest;
}

render::Mesh scaled(render::Mesh mesh, double s) {
  mesh.vertices *= s;
  return mesh;
}

}  // namespace

void PortraitOptions::Check() const {
  require(max_side >= 64 && max_side <= 4096, "portrait max_side: must be in [64, 4096]");
  style.Check();
}

PortraitOptions job_portrait_options(const JobParams& params, const std::string& feature_net,
                                     const std::string& precision) {
  // An iteration costs about what one of the texture stage costs at the same counts. On Obama
  // x Picasso (busy machine) 80 iterations of 1024 x 2048 samples took 16.4 s for style
  // distance 0.26; 60 of 512 x 1024 took 6.4 s for 0.31 (the photo's: 0.56) and looked alike,
  // so the default preset takes those (README, "The whole portrait").
  PortraitOptions o;
  texture::ImageStyleOptions& s = o.style;
  s.samples = 512;
  s.style_samples = 1024;
  if (params.preset == "fast") {
    s.iterations = 40;
    s.view_size = 192;
    o.max_side = 512;
  } else if (params.preset == "high") {
    s.iterations = 300;
    s.view_size = 384;
    s.samples = 1024;
    s.style_samples = 5000;
  } else {
    s.iterations = 60;
    s.view_size = 256;
  }
  // A job's own iteration count and view size shorten (or lengthen) the portrait too: the
  // iterations in the proportion the texture stage's change.
  if (params.iterations) {
    const int preset_iterations = texture::texture_preset(params.preset).iterations;
    s.iterations =
        std::max(1, static_cast<int>(std::lround(static_cast<double>(s.iterations) *
                                                 params.iterations / preset_iterations)));
  }
  if (params.view_size) s.view_size = params.view_size;
  s.style_weight = params.style_weight;
  s.content_weight = params.content_weight;
  s.guide_weight = params.portrait_guide_weight;
  s.seed = params.seed;
  s.feature_net = feature_net;
  s.precision = precision;
  o.Check();
  return o;
}

PortraitResult run_portrait(const cv::Mat& photo, const cv::Mat& style,
                            const geometry::GeometryResult& geo, const cv::Mat& texture,
                            const PortraitOptions& options,
                            const texture::TextureProgressFn& progress,
                            const std::atomic<bool>* cancel) {
  options.Check();
  require(!photo.empty() && photo.type() == CV_8UC3, "portrait: expected an 8-bit BGR photo");
  require(!texture.empty() && texture.type() == CV_8UC3, "portrait: expected an 8-bit texture");
  PortraitResult r;
  r.scale = std::min(1.0, static_cast<double>(options.max_side) / std::max(photo.cols, photo.rows));
  cv::Mat small = photo;
  if (r.scale < 1) {
    cv::resize(photo, small,
               cv::Size(std::max(1, static_cast<int>(std::lround(photo.cols * r.scale))),
                        std::max(1, static_cast<int>(std::lround(photo.rows * r.scale)))),
               0, 0, cv::INTER_AREA);
  }
  for (const auto& p : geo.translated)
    r.target_landmarks.push_back({p[0] * r.scale, p[1] * r.scale});
  const render::Mesh photo_mesh = scaled(geo.content_mesh, r.scale);
  r.photo = small;

  if (!options.geometry) {
    r.face_mesh = photo_mesh;
    r.start = small;
    r.face_mask = cv::Mat::zeros(small.size(), CV_32F);
  } else {
    // The stylized mesh in the photo's frame and pose; the photo follows its vertices.
    r.face_mesh = geo.mesh;
    r.face_mesh.vertices = geometry::canonical_to_photo(geo, geo.mesh.vertices) * r.scale;
    // The stylized head at the photo's pose, and the part of it that covers the photo whole
    // (its outline less the feather): folds of the warp there are not seen.
    auto start = Clock::now();
    render::RenderOptions render_options;
    render_options.texture_width = texture.cols;
    render_options.texture_height = texture.rows;
    const render::RenderBuffers buffers =
        render::render(r.face_mesh, render::photo_camera(small.cols, small.rows), render_options);
    const double face_width =
        r.face_mesh.vertices.col(0).maxCoeff() - r.face_mesh.vertices.col(0).minCoeff();
    const int feather = std::max(1, static_cast<int>(std::lround(kFeatherFraction * face_width)));
    const auto eroded = [&](int by) {
      cv::Mat out;
      cv::erode(buffers.coverage, out,
                cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * by + 1, 2 * by + 1)));
      return out;
    };
    cv::GaussianBlur(eroded(feather), r.face_mask, cv::Size(), 0.5 * feather);
    const cv::Mat hidden = eroded(2 * feather) > 0.999f;
    r.face_depth = buffers.depth;
    r.face_coverage = buffers.coverage;
    r.render_seconds = seconds_since(start);

    // The warp's control points are the mesh's rim, where the render meets the warped photo and
    // the two must agree. Inside, the render covers the photo; interior vertices as well made
    // the spline fold between close points that moved apart (Obama x Picasso: Jacobian -29 at
    // every 12th vertex, -4 at every 48th, +0.46 with the rim alone).
    start = Clock::now();
    const std::vector<int> controls = rim_vertices(r.face_mesh.faces, r.face_mesh.vertices.rows());
    std::vector<cv::Point2d> from, to;
    for (const int v : controls) {
      from.emplace_back(photo_mesh.vertices(v, 0), photo_mesh.vertices(v, 1));
      to.emplace_back(r.face_mesh.vertices(v, 0), r.face_mesh.vertices(v, 1));
    }
    r.warp = warp_photo(small, from, to, hidden);
    r.warp_seconds = seconds_since(start);

    start = Clock::now();
    const cv::Mat head = render::shade(buffers, texture, r.warp.image);
    cv::Mat alpha;
    cv::cvtColor(r.face_mask, alpha, cv::COLOR_GRAY2BGR);
    cv::Mat warped_f, head_f;
    r.warp.image.convertTo(warped_f, CV_32FC3);
    head.convertTo(head_f, CV_32FC3);
    cv::Mat blended = warped_f + alpha.mul(head_f - warped_f);
    blended.convertTo(r.start, CV_8UC3);
    r.render_seconds += seconds_since(start);
    r.warp.image.release();
  }

  r.style = texture::stylize_image(r.start, style, options.geometry ? r.start : cv::Mat(),
                                   r.face_mask, options.style, progress, cancel);
  r.image = r.style.image;
  return r;
}

nlohmann::json portrait_summary(const PortraitResult& r, const PortraitOptions& o) {
  const texture::ImageStyleOptions& s = o.style;
  nlohmann::json j = {
      {"width", r.image.cols},
      {"height", r.image.rows},
      {"scale", r.scale},
      {"geometry", o.geometry},
      {"optimize",
       {{"iterations", s.iterations},
        {"view_size", s.view_size},
        {"samples", s.samples},
        {"style_samples", s.style_samples},
        {"style_weight", s.style_weight},
        {"content_weight", s.content_weight},
        {"guide_weight", o.geometry ? s.guide_weight : 0.0},
        {"learning_rate", s.learning_rate},
        {"seed", s.seed},
        {"feature_net", r.style.feature_net},
        {"precision", r.style.precision},
        {"detail_levels", r.style.detail_levels}}},
      {"seconds",
       {{"warp", r.warp_seconds},
        {"render", r.render_seconds},
        {"optimize", r.style.optimize_seconds}}},
  };
  if (o.geometry) {
    j["warp"] = {{"strength", r.warp.strength},
                 {"min_jacobian", r.warp.min_jacobian},
                 {"max_shift_px", r.warp.max_shift_px},
                 {"ridge", r.warp.ridge},
                 {"control_error_px", r.warp.control_error_px},
                 {"control_points", r.warp.control_points}};
  }
  return j;
}

PortraitDescriptors describe_portrait(const cv::Mat& image, const render::Mesh& face_mesh,
                                      const Landmarks68& target_landmarks) {
  PortraitDescriptors d;
  d.identity = scoring::content_identity(image, face_mesh);
  d.style = scoring::image_style(image);
  try {
    const face::FaceResult found = face::FaceAnalyzer::shared()->analyze(image);
    d.landmark_nme = face::normalised_mean_error(found.face.landmarks68, target_landmarks);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kNoFace) throw;
    d.landmark_error = e.what();
  }
  return d;
}

}  // namespace p3d::portrait
