#pragma once
// `portrait3d eval-pose`: does the result come out frontal and upright, whatever the pose of
// the photo and the artwork? Cases from the research images: turned artworks with the most
// frontal photo, turned photos with the most frontal artwork, the mirror image of each such case
// (both images flipped), and synthetic turns (the frontal photo's photo-textured mesh rendered at
// yaw +-20 and +-35 degrees, used as the photo and as the artwork). For each case the geometry
// stage runs and its frontal render (views/0.png's camera, the photo's texture) is measured by
// landmarks detected on it: the yaw proxy and the jaw balance below. Mirror consistency: the
// deformed mesh of a case and of its mirror case, one mirrored, RMS over vertices / face width.
// Shape error: a synthetic photo's deformed mesh against the frontal photo's (the same face and
// artwork, so the ideal result is the same mesh). Torch-free interface.

#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"
#include "proto/job.h"

namespace p3d::evaluation {

// Nose tip (30) minus the midpoint of the outer eye corners (36, 45), over their distance, in x:
// 0 for a frontal face, about 0.25 for a clear three-quarter view, positive when the nose points
// to the viewer's right.
double yaw_proxy(const Landmarks68& points);
// Distance nose tip to jaw point 0 over the sum of it and nose tip to jaw point 16: 0.5 for a
// frontal face.
double jaw_balance(const Landmarks68& points);

// Targets of the issue: |yaw proxy| <= 0.05 and jaw balance in [0.45, 0.55].
inline constexpr double kYawProxyLimit = 0.05;
inline constexpr double kJawBalanceLow = 0.45, kJawBalanceHigh = 0.55;

// RMS distance between two meshes of one layout, `b` mirrored (x -> -x, each vertex taken from
// its mirror vertex of the UV layout), both centred, over the width of `a`: 0 when `b` is the
// mirror image of `a`.
double mirror_rms(const render::Mesh& a, const render::Mesh& b);

// RMS distance between two meshes of one layout, both centred and `a` scaled to `b`'s RMS
// radius, over the width of `b`: how far a result is from the reference shape, turn included.
double shape_rms(const render::Mesh& a, const render::Mesh& b);

// Landmarks on a frontal render and the measures from them ("found": false without a face).
nlohmann::json measure_frontal_render(const cv::Mat& render);

// How far two readings of one face disagree: `reading` of a render and `mirrored` of its
// mirror image (both measure_frontal_render), the second mirrored back. {"yaw_proxy",
// "jaw_balance"}: 0 for a detector that reads mirror images alike; null unless both found a
// face.
nlohmann::json reading_spread(const nlohmann::json& reading, const nlohmann::json& mirrored);

struct PoseEvalOptions {
  std::filesystem::path data_dir;  // research data (images/content, images/style)
  std::filesystem::path out_dir;   // eval_pose.json, eval_pose.png, cases/<name>/
  double turned_deg = 12;          // |yaw| from which an image counts as turned
  int view_size = 256;             // side of the frontal render (views/0.png at `fast`)
  // Also write each case's two input images as cases/<name>/content.png and style.png, so that
  // another build can be measured on the same inputs (`--measure`).
  bool write_inputs = false;
};

using PoseLogFn = std::function<void(const std::string& line)>;

// Runs every case; returns and writes out_dir/eval_pose.json and the contact sheet
// out_dir/eval_pose.png (per case: photo, artwork, frontal render with its landmarks).
nlohmann::json run_pose_evaluation(const PoseEvalOptions& options, const PoseLogFn& log = {});

// The measures of existing frontal renders (e.g. another build's views/0.png of the cases'
// inputs), one entry per file.
nlohmann::json measure_renders(const std::vector<std::filesystem::path>& renders);

// The report as a table: one row per case, then the pass counts.
std::string pose_summary_table(const nlohmann::json& report);

}  // namespace p3d::evaluation
