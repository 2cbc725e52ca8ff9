#pragma once
// Pictures of a result for people to look at: the fixed set of rendered views and a contact
// sheet with the content photo and the style artwork beside them.

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"
#include "proto/job.h"

namespace p3d::pipeline {

struct ResultView {
  std::string name;  // "frontal", "yaw-30", ...
  double yaw_deg = 0;
  double pitch_deg = 0;
  cv::Mat image;     // CV_8UC3 BGR
  cv::Mat coverage;  // CV_32F in [0, 1]: the mesh's share of each pixel (the face region)
};

// One view of the mesh from yaw and pitch (render::orbit_camera), `size` pixels square, on
// white, with the texture looked up (no lighting, as the method renders).
ResultView render_result_view(const render::Mesh& mesh, const cv::Mat& texture,
                              const std::string& name, double yaw_deg, double pitch_deg, int size);

// Frontal, yaw -30/-15/+15/+30 and pitch -20/+20: render_result_view of each.
std::vector<ResultView> render_result_views(const render::Mesh& mesh, const cv::Mat& texture,
                                            int size);

// The image with its 68 landmarks as dots; with `to`, a line from each point to its translated
// position and a dot there. Scaled down to at most `max_side` pixels (0 = full size).
cv::Mat draw_landmarks(const cv::Mat& image, const Landmarks68& points,
                       const Landmarks68* to = nullptr, int max_side = 0);

// One picture: content, style, then every view, each scaled to `tile` pixels high, labelled.
cv::Mat contact_sheet(const cv::Mat& content, const cv::Mat& style,
                      const std::vector<ResultView>& views, int tile = 256);

}  // namespace p3d::pipeline
