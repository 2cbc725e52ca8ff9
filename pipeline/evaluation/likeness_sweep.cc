#include "pipeline/evaluation/likeness_sweep.h"

#include <cmath>
#include <cstdio>
#include <string>

#include <opencv2/imgproc.hpp>

#include "pipeline/artifact_writer.h"
#include "proto/error.h"

namespace p3d::evaluation {
namespace {

using nlohmann::json;

std::string weight_name(double w) {
  char text[32];
  std::snprintf(text, sizeof text, "%g", w);
  return text;
}

struct Series {
  const char* key;
  const char* label;
  cv::Scalar colour;  // BGR
  int thickness;
};

}  // namespace

json run_likeness_sweep(const EvalOptions& options, const std::vector<double>& weights,
                        const EvalLogFn& log) {
  if (weights.size() < 2) {
    throw Error(ErrorCode::kInvalidArgument, "likeness sweep: give at least two weights");
  }
  for (size_t i = 0; i < weights.size(); ++i) {
    if (!(weights[i] > 0 && weights[i] <= kWeightRange.max) ||
        (i > 0 && weights[i] <= weights[i - 1])) {
      throw Error(ErrorCode::kInvalidArgument, "likeness sweep: weights must ascend, each in (0, " +
                                                   weight_name(kWeightRange.max) + "]");
    }
  }
  json points = json::array();
  for (const double w : weights) {
    EvalOptions run = options;
    run.params.content_weight = w;
    run.with_2d = false;  // the baseline does not depend on the slider
    run.out_dir = options.out_dir / ("content_weight_" + weight_name(w));
    const EvalLogFn tagged = [&](const std::string& line) {
      if (log) log("[likeness " + weight_name(w) + "] " + line);
    };
    const json report = run_evaluation(run, tagged);
    points.push_back({{"content_weight", w},
                      {"report", "content_weight_" + weight_name(w) + "/eval.json"},
                      {"ours", report.at("summary").at("ours")}});
  }
  json tradeoff = {{"control", "content_weight"},
                   {"preset", options.params.preset},
                   {"seed", options.params.seed},
                   {"identity_weight", options.identity_weight},
                   {"points", points}};
  pipeline::ArtifactWriter writer(options.out_dir);
  writer.json_file("tradeoff.json", tradeoff);
  writer.png("tradeoff.png", tradeoff_plot(tradeoff));
  return tradeoff;
}

cv::Mat tradeoff_plot(const json& tradeoff) {
  const json& points = tradeoff.at("points");
  if (points.size() < 2) throw Error(ErrorCode::kInvalidArgument, "trade-off plot: too few points");
  const int width = 760, height = 440, left = 64, right = 230, top = 40, bottom = 56;
  cv::Mat image(height, width, CV_8UC3, cv::Scalar::all(255));
  const double x0 = std::log2(points.front().at("content_weight").get<double>());
  const double x1 = std::log2(points.back().at("content_weight").get<double>());
  const auto px = [&](double w) {
    return left +
           static_cast<int>(std::lround((std::log2(w) - x0) / (x1 - x0) * (width - left - right)));
  };
  const auto py = [&](double v) {
    return top + static_cast<int>(std::lround((1.0 - v) * (height - top - bottom)));
  };
  const cv::Scalar grey(160, 160, 160), ink(40, 40, 40);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (int k = 0; k <= 4; ++k) {
    const double v = k / 4.0;
    cv::line(image, {left, py(v)}, {width - right, py(v)}, cv::Scalar::all(230));
    cv::putText(image, weight_name(v), {left - 40, py(v) + 4}, font, 0.4, ink, 1, cv::LINE_AA);
  }
  for (const json& p : points) {
    const double w = p.at("content_weight").get<double>();
    cv::line(image, {px(w), top}, {px(w), height - bottom}, cv::Scalar::all(230));
    cv::putText(image, weight_name(w), {px(w) - 10, height - bottom + 18}, font, 0.45, ink, 1,
                cv::LINE_AA);
  }
  cv::rectangle(image, {left, top}, {width - right, height - bottom}, grey);
  cv::putText(image, "likeness (content_weight), log scale", {left + 90, height - 12}, font, 0.5,
              ink, 1, cv::LINE_AA);
  const std::string title =
      "style vs likeness, preset " + tradeoff.value("preset", std::string("?")) + ", " +
      std::to_string(points.front().at("ours").at("pairs").get<int>()) + " pairs";
  cv::putText(image, title, {left, 24}, font, 0.55, ink, 1, cv::LINE_AA);
  const Series series[] = {{"identity_top1", "identity top-1", {200, 90, 20}, 3},
                           {"identity_check_top1", "identity top-1, 2nd net", {60, 160, 60}, 2},
                           {"style_top1", "style top-1", {20, 110, 230}, 3},
                           {"identity_cos_mean", "identity cosine", {230, 170, 110}, 1},
                           {"style_distance_mean", "style distance", {110, 170, 240}, 1}};
  int legend = 0;
  for (const Series& s : series) {
    std::vector<cv::Point> line;
    for (const json& p : points) {
      line.emplace_back(px(p.at("content_weight").get<double>()),
                        py(p.at("ours").at(s.key).get<double>()));
    }
    cv::polylines(image, line, false, s.colour, s.thickness, cv::LINE_AA);
    for (const cv::Point& q : line)
      cv::circle(image, q, s.thickness + 2, s.colour, -1, cv::LINE_AA);
    const int ly = top + 16 + 22 * legend++;
    cv::line(image, {width - right + 12, ly - 4}, {width - right + 36, ly - 4}, s.colour,
             s.thickness, cv::LINE_AA);
    cv::putText(image, s.label, {width - right + 42, ly}, font, 0.45, ink, 1, cv::LINE_AA);
  }
  cv::putText(image, "(distance: lower = more", {width - right + 12, top + 16 + 22 * legend + 6},
              font, 0.38, ink, 1, cv::LINE_AA);
  cv::putText(image, "like the artwork)", {width - right + 12, top + 16 + 22 * legend + 22}, font,
              0.38, ink, 1, cv::LINE_AA);
  return image;
}

}  // namespace p3d::evaluation
