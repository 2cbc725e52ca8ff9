// `portrait3d geometry --content C --style S --out DIR`: the geometry stage alone. Writes the
// deformed textured mesh (geometry.glb), the canonical texture, the landmarks, overlays and
// per-step timings (result.json), with a progress line per step.

#include <chrono>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/core/image_io.h"
#include "pipeline/export/glb_writer.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "pipeline/result_views.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;

// 68 points from a file: "x y" lines, a JSON 68x2 array, or this command's landmarks.json
// entry for `role` ("content" or "style").
Landmarks68 read_points(const std::string& path, const std::string& role) {
  const std::string bytes = core::read_file_bytes(path, role + " landmarks file");
  const size_t first = bytes.find_first_not_of(" \t\r\n");
  if (first == std::string::npos || (bytes[first] != '[' && bytes[first] != '{')) {
    return face::read_landmarks_txt(path);
  }
  try {
    nlohmann::json json = nlohmann::json::parse(bytes);
    if (json.is_object()) json = json.at(role).at("landmarks");
    return json.get<Landmarks68>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorCode::kInvalidArgument,
                path + ": expected 68 [x, y] points as JSON (" + e.what() + ")");
  }
}

void write_png(const fs::path& path, const cv::Mat& image) {
  if (!cv::imwrite(path.string(), image)) {
    throw Error(ErrorCode::kInternal, "cannot write " + path.string());
  }
}

// Front, left and right views of the deformed textured mesh, side by side.
cv::Mat draw_views(const render::Mesh& mesh, const cv::Mat& texture) {
  render::RenderOptions options;
  options.texture_width = texture.cols;
  options.texture_height = texture.rows;
  std::vector<cv::Mat> views;
  for (double yaw : {-30.0, 0.0, 30.0}) {
    const render::RenderBuffers b =
        render::render(mesh, render::orbit_camera(mesh, yaw, 0, 384, 384), options);
    views.push_back(render::shade(b, texture, cv::Scalar(255, 255, 255)));
  }
  cv::Mat row;
  cv::hconcat(views, row);
  return row;
}

int run_geometry_command(Args& args) {
  args.parse({"content", "style", "out", "scale", "content-landmarks", "style-landmarks",
              "translation", "texture-size", "subdivisions", "alpha"},
             {});
  if (args.help()) {
    std::cout << "  --scale K             geometry scale k in [0, 2] (default 1)\n"
                 "  --content-landmarks F, --style-landmarks F: 68 points (\"x y\" lines or "
                 "JSON)\n"
                 "  --translation network|linear (default linear)\n"
                 "  --texture-size N (default 1024), --subdivisions R (default 2), "
                 "--alpha A (default 0.1)\n";
    return 0;
  }
  args.expect_positionals(0, 0, "no positional arguments");
  const auto content_path = args.value("content");
  const auto style_path = args.value("style");
  const auto out_value = args.value("out");
  if (!content_path || !style_path || !out_value) {
    throw Error(ErrorCode::kInvalidArgument, "--content, --style and --out are required");
  }
  const auto start = std::chrono::steady_clock::now();
  geometry::GeometryOptions options;
  options.scale = args.double_or("scale", 1.0, 0.0, 2.0);
  options.texture_size = args.int_or("texture-size", 1024, 64, 4096);
  options.subdivisions = args.int_or("subdivisions", 2, 0, 3);
  options.alpha = args.double_or("alpha", options.alpha, 1e-6, 1e6);
  const std::string method = args.value_or("translation", "linear");
  if (method == "linear") {
    options.translation = geometry::TranslationMethod::kLinear;
  } else if (method == "network") {
    options.translation = geometry::TranslationMethod::kNetwork;
  } else {
    throw Error(ErrorCode::kInvalidArgument, "--translation must be network or linear");
  }
  if (auto f = args.value("content-landmarks"))
    options.content_landmarks = read_points(*f, "content");
  if (auto f = args.value("style-landmarks")) options.style_landmarks = read_points(*f, "style");

  const fs::path out_dir = *out_value;
  fs::create_directories(out_dir);
  const cv::Mat content = core::read_image_file(*content_path, "content image");
  const cv::Mat style = core::read_image_file(*style_path, "style image");

  auto print_step = [](const geometry::StepTime& step, int done, int total) {
    std::cout << "[geometry " << done << "/" << total << "] " << step.step << ": " << std::fixed
              << std::setprecision(1) << step.ms << " ms" << std::endl;
  };
  geometry::GeometryResult result = geometry::run_geometry(content, style, options, print_step);

  // Writing the artifacts is timed as steps of its own.
  nlohmann::json output_ms = nlohmann::json::object();
  auto timed = [&](const char* name, auto&& work) {
    const auto t0 = std::chrono::steady_clock::now();
    work();
    const std::chrono::duration<double, std::milli> ms = std::chrono::steady_clock::now() - t0;
    output_ms[name] = ms.count();
    std::cout << "[output] " << name << ": " << std::fixed << std::setprecision(1) << ms.count()
              << " ms" << std::endl;
  };
  timed("glb", [&] { exporter::write_glb(out_dir / "geometry.glb", result.mesh, result.texture); });
  timed("texture_png", [&] { write_png(out_dir / "texture_content.png", result.texture); });
  timed("overlays", [&] {
    write_png(out_dir / "overlay_content.png",
              pipeline::draw_landmarks(content, result.content.landmarks, &result.translated));
    write_png(out_dir / "overlay_style.png",
              pipeline::draw_landmarks(style, result.style.landmarks, nullptr));
    render::RenderOptions ro;
    ro.texture_width = ro.texture_height = result.texture.cols;
    render::Mesh in_photo = result.mesh;  // the result is in the canonical head frame
    in_photo.vertices = geometry::canonical_to_photo(result, result.mesh.vertices);
    const render::RenderBuffers deformed =
        render::render(in_photo, render::photo_camera(content.cols, content.rows), ro);
    write_png(out_dir / "overlay_deformed.png", render::shade(deformed, result.texture, content));
    write_png(out_dir / "views.png", draw_views(result.mesh, result.texture));
  });

  const nlohmann::json summary = geometry::geometry_summary(result);
  nlohmann::json landmarks = {
      {"content", summary["content"]},
      {"style", summary["style"]},
      {"translated", summary["translated"]},
      {"scale", options.scale},
      {"content_image",
       {{"path", *content_path}, {"width", content.cols}, {"height", content.rows}}},
      {"style_image", {{"path", *style_path}, {"width", style.cols}, {"height", style.rows}}},
  };
  landmarks["translated"]["scale"] = options.scale;
  std::ofstream(out_dir / "landmarks.json") << landmarks.dump(2) << "\n";

  nlohmann::json report = summary;
  report.erase("content");
  report.erase("style");
  report.erase("translated");
  report["detectors"] = {{"content", result.content.detector}, {"style", result.style.detector}};
  report["translation"] = result.translation;
  report["scale"] = options.scale;
  report["output_ms"] = output_ms;
  report["artifacts"] = {"geometry.glb",        "texture_content.png", "landmarks.json",
                         "overlay_content.png", "overlay_style.png",   "overlay_deformed.png",
                         "views.png",           "result.json"};
  const std::chrono::duration<double, std::milli> wall = std::chrono::steady_clock::now() - start;
  report["wall_ms"] = wall.count();
  std::ofstream(out_dir / "result.json") << report.dump(2) << "\n";
  std::cout << "wrote " << (out_dir / "geometry.glb").string() << " ("
            << result.mesh.vertices.rows() << " vertices, landmark residual "
            << std::setprecision(3) << result.landmark_residual_px << " px) in "
            << std::setprecision(0) << wall.count() << " ms" << std::endl;
  return 0;
}

P3D_COMMAND("geometry",
            "geometry --content C --style S --out DIR [--scale k] [--content-landmarks F] "
            "[--style-landmarks F] [--translation network|linear]",
            "geometry stage only: deformed textured face mesh (.glb), texture, landmarks",
            run_geometry_command);

}  // namespace
}  // namespace p3d::cli
