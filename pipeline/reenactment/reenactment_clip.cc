#include "pipeline/reenactment/reenactment_clip.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "pipeline/reenactment/mouth_interior.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"

namespace p3d::reenactment {

namespace {

// render_frame with the head's mouth interior made by the caller, once per clip.
cv::Mat draw_head(const Rig& rig, const MouthInterior& interior, const cv::Mat& texture,
                  const Motion& motion, int frame, int height) {
  const int side = kSupersampling * height;
  // The tracked frame shown: the last one at or before `frame`.
  const auto after = std::upper_bound(motion.frames.begin(), motion.frames.end(), frame);
  const size_t k = after == motion.frames.begin() ? 0 : (after - motion.frames.begin()) - 1;
  render::Mesh mesh = interior.mesh;
  mesh.vertices = interior.extend(frame_vertices(rig, motion, k));
  // The camera is fixed to the neutral head's box, so that only the head moves.
  const Eigen::Vector3d lo = rig.mesh.vertices.colwise().minCoeff().transpose();
  const Eigen::Vector3d hi = rig.mesh.vertices.colwise().maxCoeff().transpose();
  render::Camera camera = render::photo_camera(side, side);
  camera.rotation = motion.rotations.at(k).toRotationMatrix();
  camera.pivot = 0.5 * (lo + hi);
  camera.scale = 0.8 * side / std::max(hi.x() - lo.x(), hi.y() - lo.y());
  camera.offset = Eigen::Vector2d(0.5 * (side - 1), 0.5 * (side - 1));
  render::RenderOptions options;
  options.texture_width = texture.cols;
  options.texture_height = texture.rows;
  options.cull_back_faces = true;
  const cv::Mat drawn =
      render::shade(render::render(mesh, camera, options), texture, cv::Scalar::all(255));
  cv::Mat out;
  cv::resize(drawn, out, cv::Size(height, height), 0, 0, cv::INTER_AREA);
  return out;
}

}  // namespace

cv::Mat render_frame(const Rig& rig, const cv::Mat& texture, const Motion& motion, int frame,
                     int height) {
  return draw_head(rig, add_mouth_interior(rig.mesh), texture, motion, frame, height);
}

int write_reenactment_clip(const Rig& rig, const MouthInterior& interior, const cv::Mat& texture,
                           const Motion& motion, const core::Video& video,
                           const std::filesystem::path& path, int height) {
  height += height % 2;  // VP8 wants even sides
  const cv::Mat& first = video.frames.front();
  int left = std::max(2, static_cast<int>(std::lround(double(height) * first.cols / first.rows)));
  left += left % 2;
  const cv::Size size(left + height, height);
  cv::VideoWriter writer(path.string(), cv::CAP_FFMPEG, cv::VideoWriter::fourcc('V', 'P', '8', '0'),
                         video.fps, size);
  if (!writer.isOpened()) {
    throw Error(ErrorCode::kInternal, "reenactment: the WebM (VP8) encoder is not available");
  }
  cv::Mat canvas(size, CV_8UC3);
  for (int i = 0; i < static_cast<int>(video.frames.size()); ++i) {
    cv::resize(video.frames[i], canvas(cv::Rect(0, 0, left, height)), cv::Size(left, height), 0, 0,
               cv::INTER_AREA);
    draw_head(rig, interior, texture, motion, i, height)
        .copyTo(canvas(cv::Rect(left, 0, height, height)));
    writer.write(canvas);
  }
  writer.release();
  return size.width;
}

}  // namespace p3d::reenactment
