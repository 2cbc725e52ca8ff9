#include "pipeline/result_views.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"

namespace p3d::pipeline {
namespace {

struct Angle {
  const char* name;
  double yaw, pitch;
};
constexpr Angle kAngles[] = {{"frontal", 0, 0},  {"yaw-30", -30, 0}, {"yaw-15", -15, 0},
                             {"yaw+15", 15, 0},  {"yaw+30", 30, 0},  {"pitch-20", 0, -20},
                             {"pitch+20", 0, 20}};

cv::Mat labelled_tile(const cv::Mat& image, int tile, const std::string& label) {
  cv::Mat scaled;
  const double s = double(tile) / image.rows;
  cv::resize(image, scaled, cv::Size(std::max(1, int(image.cols * s + 0.5)), tile), 0, 0,
             s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  double font_scale = tile / 512.0 + 0.25;
  int baseline = 0;
  cv::Size text = cv::getTextSize(label, font, font_scale, 1, &baseline);
  // A label wider than a narrow tile would run into the next one: it is set smaller instead.
  if (text.width + 8 > scaled.cols) {
    font_scale *= double(scaled.cols - 8) / text.width;
    text = cv::getTextSize(label, font, font_scale, 1, &baseline);
  }
  cv::rectangle(scaled, cv::Rect(0, 0, text.width + 8, text.height + baseline + 8),
                cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(scaled, label, cv::Point(4, text.height + 4), font, font_scale,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return scaled;
}

cv::Point pixel(const std::array<double, 2>& p) {
  return {static_cast<int>(std::lround(p[0])), static_cast<int>(std::lround(p[1]))};
}

}  // namespace

cv::Mat draw_landmarks(const cv::Mat& image, const Landmarks68& points, const Landmarks68* to,
                       int max_side) {
  cv::Mat out = image.clone();
  const int r =
      std::max(1, static_cast<int>(std::lround(std::max(image.cols, image.rows) / 300.0)));
  for (size_t i = 0; i < points.size(); ++i) {
    cv::circle(out, pixel(points[i]), r, cv::Scalar(0, 220, 0), cv::FILLED, cv::LINE_AA);
    if (!to) continue;
    cv::line(out, pixel(points[i]), pixel((*to)[i]), cv::Scalar(0, 220, 255), 1, cv::LINE_AA);
    cv::circle(out, pixel((*to)[i]), r, cv::Scalar(0, 0, 255), cv::FILLED, cv::LINE_AA);
  }
  const int side = std::max(out.cols, out.rows);
  if (max_side > 0 && side > max_side) {
    const double s = double(max_side) / side;
    cv::resize(out, out,
               cv::Size(std::max(1, int(out.cols * s + 0.5)), std::max(1, int(out.rows * s + 0.5))),
               0, 0, cv::INTER_AREA);
  }
  return out;
}

ResultView render_result_view(const render::Mesh& mesh, const cv::Mat& texture,
                              const std::string& name, double yaw_deg, double pitch_deg, int size) {
  render::RenderOptions options;
  options.texture_width = texture.cols;
  options.texture_height = texture.rows;
  options.cull_back_faces = true;
  const render::Camera camera = render::orbit_camera(mesh, yaw_deg, pitch_deg, size, size);
  const render::RenderBuffers buffers = render::render(mesh, camera, options);
  return {name, yaw_deg, pitch_deg, render::shade(buffers, texture, cv::Scalar::all(255)),
          buffers.coverage};
}

std::vector<ResultView> render_result_views(const render::Mesh& mesh, const cv::Mat& texture,
                                            int size) {
  std::vector<ResultView> views;
  for (const Angle& angle : kAngles) {
    views.push_back(render_result_view(mesh, texture, angle.name, angle.yaw, angle.pitch, size));
  }
  return views;
}

cv::Mat contact_sheet(const cv::Mat& content, const cv::Mat& style,
                      const std::vector<ResultView>& views, int tile) {
  std::vector<cv::Mat> tiles = {labelled_tile(content, tile, "content"),
                                labelled_tile(style, tile, "style")};
  for (const ResultView& view : views) tiles.push_back(labelled_tile(view.image, tile, view.name));
  cv::Mat sheet;
  cv::hconcat(tiles, sheet);
  return sheet;
}

}  // namespace p3d::pipeline
