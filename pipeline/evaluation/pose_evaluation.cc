#include "pipeline/evaluation/pose_evaluation.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <optional>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/face/head_pose.h"
#include "pipeline/face/mirror.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/result_views.h"
#include "proto/error.h"

namespace p3d::evaluation {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

double distance(const std::array<double, 2>& a, const std::array<double, 2>& b) {
  return std::hypot(a[0] - b[0], a[1] - b[1]);
}

struct Case {
  std::string name;
  std::string kind;  // "turned_style", "turned_content", "synthetic_content", "synthetic_style"
  cv::Mat content, style;
  std::string mirror_of;  // the case this one is the mirror image of, or ""
};

struct Image {
  std::string stem;
  cv::Mat bgr;
  double yaw = 0, pitch = 0;
};

// Every readable image of a folder with a face, with its head pose.
std::vector<Image> posed_images(const fs::path& dir, const face::FaceAnalyzer& analyzer) {
  std::vector<Image> images;
  for (const fs::path& file : core::image_files_in(dir)) {
    try {
      Image image{file.stem().string(), core::read_image_file(file, file.filename().string())};
      const face::FaceResult found = analyzer.analyze(image.bgr);
      const face::HeadPose pose = face::estimate_head_pose(found.face.mesh468);
      image.yaw = pose.yaw_deg;
      image.pitch = pose.pitch_deg;
      images.push_back(std::move(image));
    } catch (const Error&) {
      // No face: not a case for the pose measure.
    }
  }
  return images;
}

const Image& most_frontal(const std::vector<Image>& images) {
  return *std::min_element(images.begin(), images.end(), [](const Image& a, const Image& b) {
    return std::abs(a.yaw) + std::abs(a.pitch) < std::abs(b.yaw) + std::abs(b.pitch);
  });
}

cv::Mat flipped(const cv::Mat& image) {
  cv::Mat out;
  cv::flip(image, out, 1);
  return out;
}

// The photo's face as the photo-textured mesh shows it at a yaw, on white, 512 px: an input of
// known turn.
cv::Mat turned_render(const geometry::GeometryResult& frontal, double yaw) {
  return pipeline::render_result_view(frontal.content_mesh_canonical, frontal.texture, "turned",
                                      yaw, 0, 512)
      .image;
}

bool passes(const json& m) {
  return m.value("found", false) && std::abs(m["yaw_proxy"].get<double>()) <= kYawProxyLimit &&
         m["jaw_balance"].get<double>() >= kJawBalanceLow &&
         m["jaw_balance"].get<double>() <= kJawBalanceHigh;
}

cv::Mat tile(const cv::Mat& image, int side) {
  cv::Mat out;
  const double s = double(side) / std::max(image.cols, image.rows);
  cv::resize(image, out,
             cv::Size(std::max(1, int(image.cols * s)), std::max(1, int(image.rows * s))), 0, 0,
             cv::INTER_AREA);
  cv::Mat square(side, side, CV_8UC3, cv::Scalar::all(255));
  out.copyTo(square(cv::Rect((side - out.cols) / 2, (side - out.rows) / 2, out.cols, out.rows)));
  return square;
}

void label(cv::Mat& image, const std::string& text, int row, const cv::Scalar& colour) {
  cv::putText(image, text, cv::Point(4, 16 + 16 * row), cv::FONT_HERSHEY_SIMPLEX, 0.45, colour, 1,
              cv::LINE_AA);
}

}  // namespace

double mirror_rms(const render::Mesh& a, const render::Mesh& b) {
  std::vector<std::array<double, 2>> uv(a.uv.rows());
  for (Eigen::Index i = 0; i < a.uv.rows(); ++i) uv[i] = {a.uv(i, 0), a.uv(i, 1)};
  const std::vector<int> mirror = face::uv_mirror_table(uv);
  const Eigen::RowVector3d ca = a.vertices.colwise().mean(), cb = b.vertices.colwise().mean();
  double sum = 0;
  for (Eigen::Index i = 0; i < a.vertices.rows(); ++i) {
    Eigen::RowVector3d q = b.vertices.row(mirror[i]) - cb;
    q.x() = -q.x();
    sum += (a.vertices.row(i) - ca - q).squaredNorm();
  }
  const double width = a.vertices.col(0).maxCoeff() - a.vertices.col(0).minCoeff();
  return std::sqrt(sum / a.vertices.rows()) / width;
}

double shape_rms(const render::Mesh& a, const render::Mesh& b) {
  if (a.vertices.rows() != b.vertices.rows() || b.vertices.rows() == 0) {
    throw Error(ErrorCode::kInvalidArgument, "shape_rms: the meshes differ in size");
  }
  const render::Vertices ca = a.vertices.rowwise() - a.vertices.colwise().mean();
  const render::Vertices cb = b.vertices.rowwise() - b.vertices.colwise().mean();
  const double size_a = ca.norm(), size_b = cb.norm();
  const double scale = size_a > 0 ? size_b / size_a : 1.0;
  const double width = b.vertices.col(0).maxCoeff() - b.vertices.col(0).minCoeff();
  return (scale * ca - cb).norm() / std::sqrt(static_cast<double>(b.vertices.rows())) / width;
}

double yaw_proxy(const Landmarks68& p) {
  const double eyes = distance(p[36], p[45]);
  if (!(eyes > 0)) throw Error(ErrorCode::kInvalidArgument, "yaw proxy: eye corners coincide");
  return (p[30][0] - 0.5 * (p[36][0] + p[45][0])) / eyes;
}

double jaw_balance(const Landmarks68& p) {
  const double left = distance(p[30], p[0]), right = distance(p[30], p[16]);
  if (!(left + right > 0)) throw Error(ErrorCode::kInvalidArgument, "jaw balance: degenerate");
  return left / (left + right);
}

json measure_frontal_render(const cv::Mat& render) {
  try {
    const face::FaceResult r = face::FaceAnalyzer::shared()->analyze(render);
    const face::HeadPose pose = face::estimate_head_pose(r.face.mesh468);
    return {{"found", true},
            {"yaw_proxy", yaw_proxy(r.face.landmarks68)},
            {"jaw_balance", jaw_balance(r.face.landmarks68)},
            {"pose", face::head_pose_json(pose)},
            {"landmarks", r.face.landmarks68}};
  } catch (const Error& e) {
    return {{"found", false}, {"error", e.what()}};
  }
}

json reading_spread(const json& reading, const json& mirrored) {
  if (!reading.value("found", false) || !mirrored.value("found", false)) return nullptr;
  // A flip negates the yaw proxy and swaps the jaw balance's sides.
  return {{"yaw_proxy",
           std::abs(reading["yaw_proxy"].get<double>() + mirrored["yaw_proxy"].get<double>())},
          {"jaw_balance", std::abs(reading["jaw_balance"].get<double>() +
                                   mirrored["jaw_balance"].get<double>() - 1)}};
}

json measure_renders(const std::vector<fs::path>& renders) {
  json out = json::array();
  for (const fs::path& file : renders) {
    json m = measure_frontal_render(core::read_image_file(file, file.string()));
    m["file"] = file.string();
    m["pass"] = passes(m);
    m.erase("landmarks");
    out.push_back(m);
  }
  return out;
}

json run_pose_evaluation(const PoseEvalOptions& options, const PoseLogFn& log) {
  const auto say = [&](const std::string& line) {
    if (log) log(line);
  };
  const auto analyzer = face::FaceAnalyzer::shared();
  const std::vector<Image> photos =
      posed_images(options.data_dir / "images" / "content", *analyzer);
  const std::vector<Image> artworks =
      posed_images(options.data_dir / "images" / "style", *analyzer);
  if (photos.empty() || artworks.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                "eval-pose: no photo or no artwork with a face under " + options.data_dir.string());
  }
  const Image& photo = most_frontal(photos);
  const Image& artwork = most_frontal(artworks);
  say("frontal photo " + photo.stem + ", frontal artwork " + artwork.stem);

  std::vector<Case> cases;
  const auto add_with_mirror = [&](const std::string& name, const std::string& kind,
                                   const cv::Mat& content, const cv::Mat& style) {
    cases.push_back({name, kind, content, style, ""});
    cases.push_back({name + "-mirror", kind, flipped(content), flipped(style), name});
  };
  for (const Image& a : artworks) {
    if (std::abs(a.yaw) >= options.turned_deg) {
      add_with_mirror("style-" + a.stem, "turned_style", photo.bgr, a.bgr);
    }
  }
  for (const Image& p : photos) {
    if (std::abs(p.yaw) >= options.turned_deg) {
      add_with_mirror("content-" + p.stem, "turned_content", p.bgr, artwork.bgr);
    }
  }
  geometry::GeometryOptions geo_options;
  geo_options.texture_size = 512;
  const geometry::GeometryResult frontal =
      geometry::run_geometry(photo.bgr, artwork.bgr, geo_options);
  for (double yaw : {-35.0, -20.0, 20.0, 35.0}) {
    const cv::Mat turned = turned_render(frontal, yaw);
    char name[32];
    std::snprintf(name, sizeof name, "yaw%+.0f", yaw);
    cases.push_back(
        {std::string("synthetic-content-") + name, "synthetic_content", turned, artwork.bgr, ""});
    cases.push_back(
        {std::string("synthetic-style-") + name, "synthetic_style", photo.bgr, turned, ""});
  }

  std::map<std::string, render::Mesh> meshes;
  json rows = json::array();
  std::vector<cv::Mat> strips;
  int passed = 0, measured = 0;
  for (size_t i = 0; i < cases.size(); ++i) {
    const Case& c = cases[i];
    json row = {{"case", c.name}, {"kind", c.kind}};
    if (options.write_inputs) {
      const fs::path dir = options.out_dir / "cases" / c.name;
      fs::create_directories(dir);
      cv::imwrite((dir / "content.png").string(), c.content);
      cv::imwrite((dir / "style.png").string(), c.style);
    }
    try {
      const geometry::GeometryResult geo = geometry::run_geometry(c.content, c.style, geo_options);
      row["content_pose"] = face::head_pose_json(geo.content.pose);
      row["style_pose"] = face::head_pose_json(geo.style.pose);
      // The face mesh's own reading, before the refinement: how much it under-reads a turn.
      row["content_mesh_pose"] = face::head_pose_json(geo.content.mesh_pose);
      row["style_mesh_pose"] = face::head_pose_json(geo.style.mesh_pose);
      const pipeline::ResultView view =
          pipeline::render_result_view(geo.mesh, geo.texture, "frontal", 0, 0, options.view_size);
      json m = measure_frontal_render(view.image);
      row["frontal"] = m;
      // The detector is not mirror-symmetric: the render's mirror image, read and mirrored back,
      // says how far one reading can be trusted.
      cv::Mat flipped_view;
      cv::flip(view.image, flipped_view, 1);
      const json spread = reading_spread(m, measure_frontal_render(flipped_view));
      if (!spread.is_null()) row["frontal_reading_spread"] = spread;
      row["pass"] = passes(m);
      passed += row["pass"].get<bool>();
      ++measured;
      if (!c.mirror_of.empty() && meshes.count(c.mirror_of)) {
        row["mirror_rms_of_face_width"] = mirror_rms(meshes[c.mirror_of], geo.mesh);
      }
      meshes[c.name] = geo.mesh;
      if (c.kind == "synthetic_content") {
        row["shape_rms_of_face_width"] = shape_rms(geo.mesh, frontal.mesh);
      }
      cv::Mat render = m.value("found", false)
                           ? pipeline::draw_landmarks(view.image, m["landmarks"].get<Landmarks68>())
                           : view.image.clone();
      render = tile(render, 256);
      char text[96];
      if (m.value("found", false)) {
        std::snprintf(text, sizeof text, "yaw proxy %+.3f  jaw %.3f", m["yaw_proxy"].get<double>(),
                      m["jaw_balance"].get<double>());
      } else {
        std::snprintf(text, sizeof text, "no face on the render");
      }
      label(render, text, 0,
            row["pass"].get<bool>() ? cv::Scalar(0, 140, 0) : cv::Scalar(0, 0, 220));
      cv::Mat left = tile(c.content, 256), right = tile(c.style, 256);
      char pose_text[64];
      std::snprintf(pose_text, sizeof pose_text, "yaw %+.1f", geo.content.pose.yaw_deg);
      label(left, c.name, 0, cv::Scalar(0, 0, 0));
      label(left, pose_text, 1, cv::Scalar(0, 0, 0));
      std::snprintf(pose_text, sizeof pose_text, "yaw %+.1f", geo.style.pose.yaw_deg);
      label(right, pose_text, 0, cv::Scalar(0, 0, 0));
      cv::Mat strip;
      cv::hconcat(std::vector<cv::Mat>{left, right, render}, strip);
      strips.push_back(strip);
      row["frontal"].erase("landmarks");
    } catch (const Error& e) {
      row["error"] = {{"code", error_code_name(e.code())}, {"message", e.what()}};
    }
    say("[" + std::to_string(i + 1) + "/" + std::to_string(cases.size()) + "] " + c.name + ": " +
        (row.contains("frontal") ? row["frontal"].dump() : row["error"].dump()));
    rows.push_back(row);
  }
  double worst_mirror = 0, worst_shape = 0, shape_sum = 0, worst_spread = 0;
  int shapes = 0;
  for (const json& row : rows) {
    if (row.contains("frontal_reading_spread")) {
      worst_spread =
          std::max(worst_spread, row["frontal_reading_spread"]["yaw_proxy"].get<double>());
    }
    if (row.contains("mirror_rms_of_face_width")) {
      worst_mirror = std::max(worst_mirror, row["mirror_rms_of_face_width"].get<double>());
    }
    if (row.contains("shape_rms_of_face_width")) {
      const double e = row["shape_rms_of_face_width"].get<double>();
      worst_shape = std::max(worst_shape, e);
      shape_sum += e;
      ++shapes;
    }
  }
  json report = {
      {"frontal_photo", photo.stem},
      {"frontal_artwork", artwork.stem},
      {"turned_deg", options.turned_deg},
      {"view_size", options.view_size},
      {"limits",
       {{"yaw_proxy", kYawProxyLimit}, {"jaw_balance", {kJawBalanceLow, kJawBalanceHigh}}}},
      {"cases", rows},
      {"passed", passed},
      {"measured", measured},
      {"worst_mirror_rms_of_face_width", worst_mirror},
      {"worst_reading_spread_of_yaw_proxy", worst_spread},
      {"synthetic_shape_rms_of_face_width",
       {{"mean", shapes ? shape_sum / shapes : 0.0}, {"worst", worst_shape}, {"cases", shapes}}}};
  fs::create_directories(options.out_dir);
  std::ofstream(options.out_dir / "eval_pose.json") << report.dump(1) << "\n";
  if (!strips.empty()) {
    cv::Mat sheet;
    cv::vconcat(strips, sheet);
    cv::imwrite((options.out_dir / "eval_pose.png").string(), sheet);
  }
  return report;
}

std::string pose_summary_table(const json& report) {
  std::string out;
  char line[256];
  std::snprintf(line, sizeof line, "%-46s %15s %15s %7s %6s %6s %7s %5s\n", "case",
                "photo yaw (mesh)", "art yaw (mesh)", "proxy", "jaw", "spread", "mirror", "pass");
  out += line;
  const auto yaw = [](const json& pose) { return pose["yaw_deg"].get<double>(); };
  for (const json& row : report["cases"]) {
    const std::string name = row["case"].get<std::string>();
    if (!row.contains("frontal")) {
      std::snprintf(line, sizeof line, "%-46s %s\n", name.c_str(),
                    row["error"]["code"].get<std::string>().c_str());
      out += line;
      continue;
    }
    const json& m = row["frontal"];
    const bool found = m.value("found", false);
    char mirror[16] = "";
    if (row.contains("mirror_rms_of_face_width")) {
      std::snprintf(mirror, sizeof mirror, "%.2f %%",
                    100 * row["mirror_rms_of_face_width"].get<double>());
    }
    const double spread = row.contains("frontal_reading_spread")
                              ? row["frontal_reading_spread"]["yaw_proxy"].get<double>()
                              : NAN;
    std::snprintf(
        line, sizeof line, "%-46s %+6.1f (%+6.1f) %+6.1f (%+6.1f) %+7.3f %6.3f %6.3f %7s %5s\n",
        name.c_str(), yaw(row["content_pose"]), yaw(row["content_mesh_pose"]),
        yaw(row["style_pose"]), yaw(row["style_mesh_pose"]),
        found ? m["yaw_proxy"].get<double>() : NAN, found ? m["jaw_balance"].get<double>() : NAN,
        spread, mirror, row["pass"].get<bool>() ? "yes" : "NO");
    out += line;
  }
  std::snprintf(line, sizeof line,
                "passed %d of %d; worst mirror RMS %.2f %% of the face width; the yaw proxy read "
                "on a render and on its mirror image differs by up to %.3f\n",
                report["passed"].get<int>(), report["measured"].get<int>(),
                100 * report["worst_mirror_rms_of_face_width"].get<double>(),
                report.value("worst_reading_spread_of_yaw_proxy", 0.0));
  out += line;
  if (report.contains("synthetic_shape_rms_of_face_width")) {
    const json& shape = report["synthetic_shape_rms_of_face_width"];
    std::snprintf(line, sizeof line,
                  "synthetic photos against the frontal photo's mesh: shape RMS mean %.2f %%, "
                  "worst %.2f %% of the face width (%d cases)\n",
                  100 * shape["mean"].get<double>(), 100 * shape["worst"].get<double>(),
                  shape["cases"].get<int>());
    out += line;
  }
  return out;
}

}  // namespace p3d::evaluation
