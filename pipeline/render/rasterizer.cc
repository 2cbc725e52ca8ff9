#include "pipeline/render/rasterizer.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "proto/error.h"

namespace p3d::render {

SampleBuffers rasterize(const Vertices& screen, const Faces& faces, int width, int height,
                        bool cull_back_faces) {
  if (width <= 0 || height <= 0) {
    throw Error(ErrorCode::kInvalidArgument, "rasterize: image size must be positive");
  }
  SampleBuffers out;
  out.triangle = cv::Mat(height, width, CV_32S, cv::Scalar(-1));
  out.barycentric = cv::Mat(height, width, CV_32FC2, cv::Scalar::all(0));
  out.depth = cv::Mat(height, width, CV_32F, cv::Scalar(std::numeric_limits<float>::infinity()));

  for (Eigen::Index f = 0; f < faces.rows(); ++f) {
    const double ax = screen(faces(f, 0), 0), ay = screen(faces(f, 0), 1);
    const double bx = screen(faces(f, 1), 0), by = screen(faces(f, 1), 1);
    const double cx = screen(faces(f, 2), 0), cy = screen(faces(f, 2), 1);
    // Twice the signed area; negative when the face turns towards the viewer (see mesh.h).
    const double area = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax);
    if (area == 0 || (cull_back_faces && area > 0)) continue;
    const int x0 = std::max(0, static_cast<int>(std::ceil(std::min({ax, bx, cx}))));
    const int x1 = std::min(width - 1, static_cast<int>(std::floor(std::max({ax, bx, cx}))));
    const int y0 = std::max(0, static_cast<int>(std::ceil(std::min({ay, by, cy}))));
    const int y1 = std::min(height - 1, static_cast<int>(std::floor(std::max({ay, by, cy}))));
    if (x0 > x1 || y0 > y1) continue;
    const double inv = 1.0 / area;
    const double za = screen(faces(f, 0), 2), zb = screen(faces(f, 1), 2),
                 zc = screen(faces(f, 2), 2);
    // Barycentric weights of b and c are affine in (x, y): w = w0 + dx * x + dy * y.
    const double b_dx = (cy - ay) * inv, b_dy = -(cx - ax) * inv;
    const double c_dx = -(by - ay) * inv, c_dy = (bx - ax) * inv;
    const double b_0 = -(b_dx * ax + b_dy * ay), c_0 = -(c_dx * ax + c_dy * ay);
    for (int y = y0; y <= y1; ++y) {
      auto* tri_row = out.triangle.ptr<int>(y);
      auto* bary_row = out.barycentric.ptr<cv::Vec2f>(y);
      auto* depth_row = out.depth.ptr<float>(y);
      double wb = b_0 + b_dx * x0 + b_dy * y;
      double wc = c_0 + c_dx * x0 + c_dy * y;
      for (int x = x0; x <= x1; ++x, wb += b_dx, wc += c_dx) {
        const double wa = 1.0 - wb - wc;
        if (wa < 0 || wb < 0 || wc < 0) continue;
        const float z = static_cast<float>(wa * za + wb * zb + wc * zc);
        if (z >= depth_row[x]) continue;
        depth_row[x] = z;
        tri_row[x] = static_cast<int>(f);
        bary_row[x] = cv::Vec2f(static_cast<float>(wb), static_cast<float>(wc));
      }
    }
  }
  return out;
}

RenderBuffers render(const Mesh& mesh, const Camera& camera, const RenderOptions& options) {
  validate_mesh(mesh);
  if (camera.width <= 0 || camera.height <= 0) {
    throw Error(ErrorCode::kInvalidArgument, "render: camera size must be positive");
  }
  if (options.supersample < 1 || options.supersample > 8) {
    throw Error(ErrorCode::kInvalidArgument, "render: supersample must be in [1, 8]");
  }
  if (options.texture_width <= 0 || options.texture_height <= 0) {
    throw Error(ErrorCode::kInvalidArgument, "render: texture size must be positive");
  }
  const int ss = options.supersample;
  RenderBuffers out;
  out.uv = cv::Mat(camera.height, camera.width, CV_32FC2, cv::Scalar::all(0));
  out.coverage = cv::Mat(camera.height, camera.width, CV_32F, cv::Scalar(0));
  out.depth = cv::Mat(camera.height, camera.width, CV_32F,
                      cv::Scalar(std::numeric_limits<float>::infinity()));
  out.triangle = cv::Mat(camera.height, camera.width, CV_32S, cv::Scalar(-1));
  if (mesh.vertices.rows() == 0) return out;

  Vertices screen = project(camera, mesh.vertices);
  // Only the pixels under the mesh's screen box are sampled: a head fills a fraction of most
  // views, and the fine buffers of a whole view cost more to allocate and scan than to fill.
  const double pad = 1.0;
  const int x0 = std::max(0, static_cast<int>(std::floor(screen.col(0).minCoeff() - pad)));
  const int y0 = std::max(0, static_cast<int>(std::floor(screen.col(1).minCoeff() - pad)));
  const int x1 =
      std::min(camera.width - 1, static_cast<int>(std::ceil(screen.col(0).maxCoeff() + pad)));
  const int y1 =
      std::min(camera.height - 1, static_cast<int>(std::ceil(screen.col(1).maxCoeff() + pad)));
  if (x0 > x1 || y0 > y1) return out;
  // Sample k of pixel i sits at i - 0.5 + (k + 0.5) / ss; on the fine grid of the box that is
  // (i - x0) * ss + k.
  screen.col(0) = ((screen.col(0).array() - x0 + 0.5) * ss - 0.5).matrix();
  screen.col(1) = ((screen.col(1).array() - y0 + 0.5) * ss - 0.5).matrix();
  const SampleBuffers fine = rasterize(screen, mesh.faces, (x1 - x0 + 1) * ss, (y1 - y0 + 1) * ss,
                                       options.cull_back_faces);
  const double tw = options.texture_width, th = options.texture_height;
  const float inv_samples = 1.0f / static_cast<float>(ss * ss);
  const auto connected = [&](int f, int g) {
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) {
        if (mesh.faces(f, i) == mesh.faces(g, j)) return true;
      }
    }
    return false;
  };
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      float nearest = std::numeric_limits<float>::infinity();
      int nearest_tri = -1, covered = 0;
      for (int sy = 0; sy < ss; ++sy) {
        const int fy = (y - y0) * ss + sy;
        const int* tri_row = fine.triangle.ptr<int>(fy);
        const float* depth_row = fine.depth.ptr<float>(fy);
        for (int sx = 0; sx < ss; ++sx) {
          const int fx = (x - x0) * ss + sx;
          if (tri_row[fx] < 0) continue;
          ++covered;
          if (depth_row[fx] < nearest) {
            nearest = depth_row[fx];
            nearest_tri = tri_row[fx];
          }
        }
      }
      if (covered == 0) continue;
      // The texel coordinates come from the nearest surface only: samples of faces that share
      // no vertex with the nearest one lie across an occluding edge or the mouth's own patch,
      // and a mean with theirs addressed texels of neither (a dotted dark line under the
      // nostrils, where the nose hides the cheek).
      double u_sum = 0, v_sum = 0;
      int used = 0;
      for (int sy = 0; sy < ss; ++sy) {
        const int fy = (y - y0) * ss + sy;
        const int* tri_row = fine.triangle.ptr<int>(fy);
        const cv::Vec2f* bary_row = fine.barycentric.ptr<cv::Vec2f>(fy);
        for (int sx = 0; sx < ss; ++sx) {
          const int fx = (x - x0) * ss + sx;
          const int f = tri_row[fx];
          if (f < 0 || (f != nearest_tri && !connected(f, nearest_tri))) continue;
          const double wb = bary_row[fx][0], wc = bary_row[fx][1], wa = 1.0 - wb - wc;
          const int a = mesh.faces(f, 0), b = mesh.faces(f, 1), c = mesh.faces(f, 2);
          u_sum += wa * mesh.uv(a, 0) + wb * mesh.uv(b, 0) + wc * mesh.uv(c, 0);
          v_sum += wa * mesh.uv(a, 1) + wb * mesh.uv(b, 1) + wc * mesh.uv(c, 1);
          ++used;
        }
      }
      out.uv.at<cv::Vec2f>(y, x) =
          cv::Vec2f(static_cast<float>(u_sum / used * tw), static_cast<float>(v_sum / used * th));
      out.coverage.at<float>(y, x) = static_cast<float>(covered) * inv_samples;
      out.depth.at<float>(y, x) = nearest;
      out.triangle.at<int>(y, x) = nearest_tri;
    }
  }
  return out;
}

cv::Mat shade(const RenderBuffers& buffers, const cv::Mat& texture, const cv::Mat& background) {
  if (texture.empty() || texture.depth() != CV_8U) {
    throw Error(ErrorCode::kInvalidArgument, "shade: texture must be a non-empty 8-bit image");
  }
  if (background.size() != buffers.uv.size() || background.type() != texture.type()) {
    throw Error(ErrorCode::kInvalidArgument, "shade: background must match the view and texture");
  }
  const int channels = texture.channels();
  cv::Mat map = buffers.uv - cv::Scalar(0.5, 0.5);  // cv::remap puts texel centres at integers
  cv::Mat looked_up;
  cv::remap(texture, looked_up, map, cv::noArray(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  cv::Mat colour, back, alpha;
  looked_up.convertTo(colour, CV_MAKETYPE(CV_32F, channels));
  background.convertTo(back, CV_MAKETYPE(CV_32F, channels));
  cv::merge(std::vector<cv::Mat>(channels, buffers.coverage), alpha);
  const cv::Mat blended = colour.mul(alpha) + back.mul(cv::Scalar::all(1.0) - alpha);
  cv::Mat out;
  blended.convertTo(out, texture.type());
  return out;
}

cv::Mat shade(const RenderBuffers& buffers, const cv::Mat& texture, const cv::Scalar& background) {
  return shade(buffers, texture, cv::Mat(buffers.uv.size(), texture.type(), background));
}

}  // namespace p3d::render
