// `portrait3d eval-detection`: detection rates on the dev photos and artworks and landmark
// error on the hand-marked caricatures, for dlib alone and for the pipeline's paths.

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <map>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/core/assets.h"
#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;

struct MethodSpec {
  const char* name;
  face::Method method;
};
// dlib alone is the baseline; "blazeface" forces the artwork path; "auto" is the product.
constexpr MethodSpec kMethods[] = {{"dlib", face::Method::kDlib},
                                   {"blazeface", face::Method::kBlazeface},
                                   {"auto", face::Method::kAuto}};

struct Outcome {
  bool found = false;
  std::string detector;
  double ms = 0.0;
  Landmarks68 landmarks;
};

Outcome try_method(const face::FaceAnalyzer& analyzer, const cv::Mat& image, face::Method method,
                   const std::string& label) {
  face::FaceOptions options;
  options.label = label;
  options.method = method;
  options.with_mesh = false;
  const auto start = std::chrono::steady_clock::now();
  Outcome out;
  try {
    const face::FaceResult result = analyzer.analyze(image, options);
    out.found = true;
    out.detector = result.face.detector;
    out.landmarks = result.face.landmarks68;
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kNoFace) throw;
  }
  out.ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
  return out;
}

void detection_rates(const face::FaceAnalyzer& analyzer, const fs::path& dir,
                     const std::string& title) {
  const std::vector<fs::path> files = core::image_files_in(dir);
  std::printf("\n%s (%s): %zu images\n", title.c_str(), dir.string().c_str(), files.size());
  std::printf("  %-40s", "image");
  for (const MethodSpec& m : kMethods) std::printf(" %-28s", m.name);
  std::printf("\n");
  std::map<std::string, int> found;
  for (const fs::path& file : files) {
    const cv::Mat image = core::read_image_file(file, file.filename().string());
    std::printf("  %-40s", file.filename().string().c_str());
    for (const MethodSpec& m : kMethods) {
      const Outcome o = try_method(analyzer, image, m.method, file.filename().string());
      found[m.name] += o.found;
      const std::string cell =
          (o.found ? o.detector : std::string("-")) + " " + std::to_string(int(o.ms + 0.5)) + "ms";
      std::printf(" %-28s", cell.c_str());
    }
    std::printf("\n");
  }
  std::printf("  detection rate:");
  for (const MethodSpec& m : kMethods) {
    std::printf("  %s %d/%zu", m.name, found[m.name], files.size());
  }
  std::printf("\n");
}

void caricature_error(const face::FaceAnalyzer& analyzer, const fs::path& dir) {
  std::vector<fs::path> files;
  for (const fs::path& image : core::image_files_in(dir)) {
    if (fs::exists(fs::path(image).replace_extension(".txt"))) files.push_back(image);
  }
  std::printf("\nlandmark error on hand-marked caricatures (%s): %zu images\n",
              dir.string().c_str(), files.size());
  std::printf("  NME = mean point error / outer-eye-corner distance (36-45) of the marks\n");
  std::map<std::string, double> sum, jaw, inner;
  std::map<std::string, int> found;
  std::map<std::string, std::vector<double>> all;
  for (const fs::path& file : files) {
    const Landmarks68 truth =
        face::read_landmarks_txt(fs::path(file).replace_extension(".txt").string());
    const cv::Mat image = core::read_image_file(file, file.filename().string());
    std::printf("  %-10s", file.filename().string().c_str());
    for (const MethodSpec& m : kMethods) {
      const Outcome o = try_method(analyzer, image, m.method, file.filename().string());
      if (!o.found) {
        std::printf("  %s: no face     ", m.name);
        continue;
      }
      const double nme = face::normalised_mean_error(o.landmarks, truth);
      // The jaw (0-16) lies on a silhouette the detectors see least well: split it out.
      jaw[m.name] += face::normalised_mean_error(o.landmarks, truth, 0, 17);
      inner[m.name] += face::normalised_mean_error(o.landmarks, truth, 17, 68);
      sum[m.name] += nme;
      ++found[m.name];
      all[m.name].push_back(nme);
      std::printf("  %s: %5.1f%% (%s)", m.name, 100 * nme, o.detector.c_str());
    }
    std::printf("\n");
  }
  for (const MethodSpec& m : kMethods) {
    std::vector<double>& v = all[m.name];
    std::sort(v.begin(), v.end());
    const double median = v.empty() ? 0.0 : v[v.size() / 2];
    const double n = std::max(1, found[m.name]);
    std::printf(
        "  %-10s faces %2d/%zu  mean NME %5.2f%%  median %5.2f%%  (jaw 0-16 %5.2f%%, inner 17-67 "
        "%5.2f%%)\n",
        m.name, found[m.name], files.size(), 100 * sum[m.name] / n, 100 * median,
        100 * jaw[m.name] / n, 100 * inner[m.name] / n);
  }
}

int run_eval_detection(Args& args) {
  args.parse({"data"}, {});
  if (args.help()) {
    std::cout << "  --data DIR   research data (default ../shared/data): images/content, "
                 "images/style, landmarks/caricature\n";
    return 0;
  }
  args.expect_positionals(0, 0, "no positional arguments");
  const fs::path data =
      args.has("data") ? fs::path(*args.value("data")) : core::research_data_dir();
  if (!fs::is_directory(data)) {
    throw Error(ErrorCode::kInvalidArgument, "--data " + data.string() + " is not a directory");
  }
  const auto analyzer = face::FaceAnalyzer::shared();
  std::printf(
      "models loaded in %.0f ms; methods: dlib = HOG + dlib68 only; blazeface = "
      "BlazeFace + face mesh + VTX68; auto = blazeface refined by dlib68 on the image warped to "
      "dlib's mean shape (HOG + dlib68 where BlazeFace finds no face)\n",
      analyzer->load_ms());
  detection_rates(*analyzer, data / "images" / "content", "photos");
  detection_rates(*analyzer, data / "images" / "style", "artworks");
  caricature_error(*analyzer, data / "landmarks" / "caricature");
  return 0;
}

P3D_COMMAND("eval-detection", "eval-detection [--data DIR]",
            "detection rate and caricature landmark error, dlib vs the pipeline",
            run_eval_detection);

}  // namespace
}  // namespace p3d::cli
