// `portrait3d landmarks IMAGE`: face box, 68 landmarks and the 468-point mesh as JSON.

#include <chrono>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/face/head_pose.h"
#include "pipeline/face/mirror.h"
#include "pipeline/geometry/pose_refinement.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

face::Method parse_method(const std::string& name) {
  if (name == "auto") return face::Method::kAuto;
  if (name == "dlib") return face::Method::kDlib;
  if (name == "blazeface") return face::Method::kBlazeface;
  throw Error(ErrorCode::kInvalidArgument, "--method must be auto, dlib or blazeface, not " + name);
}

FaceBox parse_box(const std::string& text) {
  std::istringstream in(text);
  FaceBox box;
  char c1 = 0, c2 = 0, c3 = 0;
  if (!(in >> box.x >> c1 >> box.y >> c2 >> box.width >> c3 >> box.height) || c1 != ',' ||
      c2 != ',' || c3 != ',' || !in.eof()) {
    throw Error(ErrorCode::kInvalidArgument, "--box must be X,Y,W,H in pixels, not " + text);
  }
  return box;
}

// A landmarks file: 68 lines "x y", or JSON (a 68x2 array, or this command's own output).
Landmarks68 read_landmarks(const std::string& path) {
  const std::string bytes = core::read_file_bytes(path, "landmarks file");
  const size_t first = bytes.find_first_not_of(" \t\r\n");
  if (first == std::string::npos || (bytes[first] != '[' && bytes[first] != '{')) {
    return face::read_landmarks_txt(path);
  }
  try {
    nlohmann::json json = nlohmann::json::parse(bytes);
    if (json.is_object()) json = json.at("faces").at(0).at("landmarks68");
    return json.get<Landmarks68>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(ErrorCode::kInvalidArgument,
                path + ": expected 68 [x, y] points as JSON (" + e.what() + ")");
  }
}

void draw_overlay(const cv::Mat& bgr, const face::Face& face, const face::CanonicalMesh& canonical,
                  const std::string& path) {
  cv::Mat out = bgr.clone();
  const double unit = std::max(1.0, std::max(face.box.width, face.box.height) / 200.0);
  const int thin = std::max(1, int(std::lround(unit / 2)));
  if (!face.mesh468.empty()) {
    for (const auto& t : canonical.triangles) {
      std::vector<cv::Point> poly;
      for (int v : t)
        poly.emplace_back(int(std::lround(face.mesh468[v][0])),
                          int(std::lround(face.mesh468[v][1])));
      cv::polylines(out, poly, true, cv::Scalar(80, 200, 80), thin, cv::LINE_AA);
    }
  }
  cv::rectangle(out, cv::Rect2d(face.box.x, face.box.y, face.box.width, face.box.height),
                cv::Scalar(255, 160, 0), int(std::lround(2 * unit)));
  for (const auto& p : face.landmarks68) {
    cv::circle(out, cv::Point(int(std::lround(p[0])), int(std::lround(p[1]))),
               int(std::lround(2 * unit)), cv::Scalar(0, 0, 255), cv::FILLED, cv::LINE_AA);
  }
  if (!cv::imwrite(path, out)) {
    throw Error(ErrorCode::kInvalidArgument, "cannot write overlay " + path);
  }
}

// `refined`: the head pose as a job finds it (geometry::refine_head_pose on the mirror-averaged
// analysis), so that `pose` is the one `result.json` reports for the same image; `mesh_pose` is
// this analysis' face mesh's own estimate.
nlohmann::json face_json(const face::Face& face,
                         const std::optional<geometry::PoseRefinement>& refined) {
  nlohmann::json mesh = nlohmann::json::array();
  for (const auto& p : face.mesh468) mesh.push_back({p[0], p[1], p[2]});
  nlohmann::json json = {{"box", {face.box.x, face.box.y, face.box.width, face.box.height}},
                         {"landmarks68", face.landmarks68},
                         {"mesh468", mesh},
                         {"detector", face.detector},
                         {"score", face.score}};
  // The head pose needs the mesh (--no-mesh on the dlib path has none).
  if (!face.mesh468.empty())
    json["mesh_pose"] = face::head_pose_json(face::estimate_head_pose(face.mesh468));
  if (refined) {
    json["pose"] = face::head_pose_json(refined->pose);
    json["pose_rounds"] = refined->rounds;
  }
  return json;
}

int run_landmarks(Args& args) {
  args.parse({"out", "overlay", "landmarks", "box", "method"}, {"no-mesh"});
  if (args.help()) {
    std::cout << "  --out FILE         write the JSON here instead of stdout\n"
                 "  --overlay FILE.png draw the box, the 68 points and the mesh\n"
                 "  --landmarks FILE   use these 68 points (lines \"x y\" or JSON)\n"
                 "  --box X,Y,W,H      face box hint instead of detection\n"
                 "  --method M         auto (default), dlib or blazeface\n"
                 "  --no-mesh          skip the face mesh when dlib gives the 68 points\n"
                 "  pose: the head pose as a job refines it (result.json's); mesh_pose: the face "
                 "mesh's own estimate\n";
    return 0;
  }
  args.expect_positionals(1, 1, "one IMAGE");
  const std::string image_path = args.positionals()[0];
  const auto start = std::chrono::steady_clock::now();
  const auto ms = [](auto from) {
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - from)
        .count();
  };

  face::FaceOptions options;
  options.label = "image " + image_path;
  options.method = parse_method(args.value_or("method", "auto"));
  options.with_mesh = !args.has("no-mesh");
  if (auto box = args.value("box")) options.box = parse_box(*box);
  if (auto file = args.value("landmarks")) options.landmarks = read_landmarks(*file);
  const cv::Mat image = core::read_image_file(image_path, options.label);
  const double read_ms = ms(start);

  spdlog::info("landmarks: loading models");
  const auto analyzer = face::FaceAnalyzer::shared();
  spdlog::info("landmarks: detecting on {} ({}x{})", image_path, image.cols, image.rows);
  const face::FaceResult result = analyzer->analyze(image, options);
  if (result.faces_found > 1) {
    spdlog::info("landmarks: {} faces found, using the largest", result.faces_found);
  }

  // The refinement needs a face mesh (--no-mesh on the dlib path has none).
  std::optional<geometry::PoseRefinement> refined;
  const auto pose_start = std::chrono::steady_clock::now();
  if (!result.face.mesh468.empty()) {
    const face::FaceResult mirrored = face::analyze_with_mirror(*analyzer, image, options, result);
    refined = geometry::refine_head_pose(*analyzer, image, mirrored.face.mesh468);
  }
  const double pose_ms = ms(pose_start);

  nlohmann::json json = {{"image", {{"width", image.cols}, {"height", image.rows}}},
                         {"faces", {face_json(result.face, refined)}},
                         {"faces_found", result.faces_found},
                         {"timings_ms",
                          {{"read", read_ms},
                           {"model_load", analyzer->load_ms()},
                           {"detection", result.timings.detection_ms},
                           {"landmarks", result.timings.landmarks_ms},
                           {"mesh", result.timings.mesh_ms},
                           {"pose", pose_ms},
                           {"total", ms(start)}}}};
  if (auto overlay = args.value("overlay"))
    draw_overlay(image, result.face, analyzer->canonical(), *overlay);
  json["timings_ms"]["total"] = ms(start);

  const std::string text = json.dump(1) + "\n";
  if (auto out = args.value("out")) {
    std::ofstream file(*out);
    if (!(file << text) || !file.flush()) {
      throw Error(ErrorCode::kInvalidArgument, "cannot write " + *out);
    }
    spdlog::info("landmarks: wrote {}", *out);
  } else {
    std::cout << text;
  }
  return 0;
}

P3D_COMMAND("landmarks",
            "landmarks IMAGE [--out FILE] [--overlay FILE.png] [--landmarks FILE] "
            "[--box X,Y,W,H] [--method auto|dlib|blazeface] [--no-mesh]",
            "detect the face: box, 68 landmarks, the 468-point mesh and the head pose as JSON",
            run_landmarks);

}  // namespace
}  // namespace p3d::cli
