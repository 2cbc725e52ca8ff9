#include "pipeline/face/face_detector.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <mutex>
#include <sstream>

#include <dlib/image_processing.h>
#include <dlib/image_processing/frontal_face_detector.h>
#include <dlib/image_transforms.h>
#include <dlib/opencv/cv_image.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/assets.h"
#include "pipeline/face/mesh_models.h"
#include "proto/error.h"

namespace p3d::face {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

// HOG runs on at most this long side (faces in portraits are large; more pixels only cost time).
constexpr int kHogMaxSide = 1024;
// Below this long side HOG gets a second try on a 2x pyramid_up image (its window is 80 px).
constexpr int kHogUpsampleBelow = 800;
// BlazeFace: faces counted above this probability.
constexpr double kBlazefaceMinScore = 0.5;
// BlazeFace misses faces that fill most of the frame (close-up drawings): when it finds none,
// it looks again with the image centred on a canvas this many times its long side.
constexpr double kBlazefaceZoomOut = 2.0;
// Face-mesh crop side / extent of the mesh points in the levelled frame (MediaPipe's ROI).
constexpr double kMeshCropScale = 1.5;
// First crop around a BlazeFace box: the box enlarged as @vladmandic/human does.
constexpr double kBlazefaceCropScale = 1.4;
// First crop around 68 landmarks: their extent lacks the forehead the mesh covers.
constexpr double kLandmarkCropScale = 1.8;

// Mesh points of the outer eye corners (iBUG 36 and 45) that fix the roll of the crop.
constexpr int kMeshRightEyeOuter = 33;
constexpr int kMeshLeftEyeOuter = 263;

// Refinement of mesh landmarks by dlib's predictor (see refine_landmarks): the warped image
// holds the predictor's unit box with this margin (in box sides) around it; two affine passes,
// then one thin-plate-spline pass with this smoothing (unit-box units). Chosen on the odd-numbered
// research caricatures, checked on the even ones (eval-detection).
constexpr double kRefineMargin = 0.5;
constexpr int kRefineAffinePasses = 2;
constexpr double kRefineTpsSmoothing = 1.0;
// The spline is evaluated on a grid this many pixels apart and interpolated in between.
constexpr int kTpsGridStep = 4;

using Point2 = std::array<double, 2>;

double box_area(const FaceBox& b) {
  return b.width * b.height;
}

void sort_largest_first(std::vector<Detection>& detections) {
  std::stable_sort(
      detections.begin(), detections.end(),
      [](const Detection& a, const Detection& b) { return box_area(a.box) > box_area(b.box); });
}

// A square crop of side `side` centred on (cx, cy), rotated by `angle` (radians, image y down).
struct Crop {
  double cx = 0, cy = 0, side = 0, angle = 0;

  // image = centre + R(angle) * s * (crop - h), s = side / input, h = input / 2
  cv::Matx23d to_image() const {
    const double s = side / detail::kMeshInput;
    const double c = std::cos(angle) * s, n = std::sin(angle) * s;
    const double h = detail::kMeshInput / 2.0;
    return {c, -n, cx - c * h + n * h, n, c, cy - n * h - c * h};
  }
};

// The square crop around `points`, levelled so the line right -> left eye is horizontal.
Crop crop_around(const std::vector<Point2>& points, const Point2& right_eye, const Point2& left_eye,
                 double scale) {
  Crop crop;
  crop.angle = std::atan2(left_eye[1] - right_eye[1], left_eye[0] - right_eye[0]);
  const double c = std::cos(crop.angle), s = std::sin(crop.angle);
  double u0 = 1e30, u1 = -1e30, v0 = 1e30, v1 = -1e30;
  for (const Point2& p : points) {  // extent in the levelled frame
    const double u = c * p[0] + s * p[1], v = -s * p[0] + c * p[1];
    u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
  }
  const double uc = (u0 + u1) / 2, vc = (v0 + v1) / 2;
  crop.cx = c * uc - s * vc;
  crop.cy = s * uc + c * vc;
  crop.side = scale * std::max(u1 - u0, v1 - v0);
  return crop;
}

std::vector<Point2> xy_of(const Mesh468& mesh) {
  std::vector<Point2> xy(mesh.size());
  for (size_t i = 0; i < mesh.size(); ++i) xy[i] = {mesh[i][0], mesh[i][1]};
  return xy;
}

FaceBox bounding_box(const std::vector<Point2>& points) {
  double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
  for (const Point2& p : points) {
    x0 = std::min(x0, p[0]), x1 = std::max(x1, p[0]), y0 = std::min(y0, p[1]),
    y1 = std::max(y1, p[1]);
  }
  return {x0, y0, x1 - x0, y1 - y0};
}

// Largest t >= 0 where centre + t * dir leaves the convex polygon `hull`.
double ray_exit(const std::vector<cv::Point2f>& hull, const Point2& centre, const Point2& dir) {
  double best = 0.0;
  for (size_t i = 0; i < hull.size(); ++i) {
    const cv::Point2d a = hull[i], b = hull[(i + 1) % hull.size()];  // float: convexHull's type
    const double ex = b.x - a.x, ey = b.y - a.y;
    const double den = dir[0] * ey - dir[1] * ex;
    if (std::abs(den) < 1e-12) continue;
    const double ax = a.x - centre[0], ay = a.y - centre[1];
    const double t = (ax * ey - ay * ex) / den;          // along the ray
    const double u = (ax * dir[1] - ay * dir[0]) / den;  // along the edge
    if (t > best && u >= 0.0 && u <= 1.0) best = t;
  }
  return best;
}

// Least-squares 2x3 affine map taking `from` to `to` (same length, at least 3 points).
cv::Matx23d fit_affine(const std::vector<Point2>& from, const std::vector<Point2>& to) {
  const int n = int(from.size());
  cv::Mat a(n, 3, CV_64F), b(n, 2, CV_64F), x;
  for (int i = 0; i < n; ++i) {
    a.at<double>(i, 0) = from[i][0], a.at<double>(i, 1) = from[i][1], a.at<double>(i, 2) = 1;
    b.at<double>(i, 0) = to[i][0], b.at<double>(i, 1) = to[i][1];
  }
  cv::solve(a, b, x, cv::DECOMP_SVD);
  return {x.at<double>(0, 0), x.at<double>(1, 0), x.at<double>(2, 0),
          x.at<double>(0, 1), x.at<double>(1, 1), x.at<double>(2, 1)};
}

Point2 apply(const cv::Matx23d& m, const Point2& p) {
  return {m(0, 0) * p[0] + m(0, 1) * p[1] + m(0, 2), m(1, 0) * p[0] + m(1, 1) * p[1] + m(1, 2)};
}

// Root-mean-square distance of points from their centroid: a rotation-free size.
double spread(const std::vector<Point2>& points) {
  Point2 c{0, 0};
  for (const Point2& p : points) c = {c[0] + p[0] / points.size(), c[1] + p[1] / points.size()};
  double sum = 0;
  for (const Point2& p : points)
    sum += (p[0] - c[0]) * (p[0] - c[0]) + (p[1] - c[1]) * (p[1] - c[1]);
  return std::sqrt(sum / points.size());
}

// Thin-plate spline from control points to targets, smoothed by `smoothing` (the identity of
// the kernel matrix gets it added, so the map only approximates the targets).
class ThinPlateSpline {
 public:
  ThinPlateSpline(const std::vector<Point2>& from, const std::vector<Point2>& to, double smoothing)
      : from_(from) {
    const int n = int(from.size());
    cv::Mat l = cv::Mat::zeros(n + 3, n + 3, CV_64F), b = cv::Mat::zeros(n + 3, 2, CV_64F);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < n; ++j) l.at<double>(i, j) = kernel(from[i], from[j]);
      l.at<double>(i, i) += smoothing;
      const double row[3] = {1, from[i][0], from[i][1]};
      for (int k = 0; k < 3; ++k) l.at<double>(i, n + k) = l.at<double>(n + k, i) = row[k];
      b.at<double>(i, 0) = to[i][0], b.at<double>(i, 1) = to[i][1];
    }
    cv::solve(l, b, weights_, cv::DECOMP_SVD);
  }

  Point2 operator()(const Point2& p) const {
    const int n = int(from_.size());
    Point2 out{0, 0};
    for (int k = 0; k < 2; ++k) {
      out[k] = weights_.at<double>(n, k) + weights_.at<double>(n + 1, k) * p[0] +
               weights_.at<double>(n + 2, k) * p[1];
    }
    for (int i = 0; i < n; ++i) {
      const double u = kernel(p, from_[i]);
      out[0] += weights_.at<double>(i, 0) * u;
      out[1] += weights_.at<double>(i, 1) * u;
    }
    return out;
  }

 private:
  static double kernel(const Point2& a, const Point2& b) {
    const double r2 = (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]);
    return r2 > 1e-12 ? r2 * std::log(r2) : 0.0;
  }
  std::vector<Point2> from_;
  cv::Mat weights_;
};

// dlib's HOG detector keeps scratch buffers in the object: one per thread.
dlib::frontal_face_detector& hog_detector() {
  static thread_local dlib::frontal_face_detector detector = dlib::get_frontal_face_detector();
  return detector;
}

std::vector<Detection> run_hog(const dlib::array2d<unsigned char>& image, double to_original) {
  std::vector<std::pair<double, dlib::rectangle>> hits;
  hog_detector()(image, hits, 0.0);
  std::vector<Detection> out;
  for (const auto& [score, r] : hits) {
    Detection d;
    d.box = {r.left() * to_original, r.top() * to_original, r.width() * to_original,
             r.height() * to_original};
    d.score = score;
    out.push_back(d);
  }
  return out;
}

void check_bgr(const cv::Mat& bgr, const std::string& label) {
  if (bgr.empty() || bgr.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidImage, label + ": expected a non-empty 8-bit colour image");
  }
}

void check_box(const FaceBox& box, int width, int height, const std::string& label) {
  const bool finite = std::isfinite(box.x) && std::isfinite(box.y) && std::isfinite(box.width) &&
                      std::isfinite(box.height);
  if (!finite || box.width < 8 || box.height < 8 || box.x + box.width <= 0 ||
      box.y + box.height <= 0 || box.x >= width || box.y >= height) {
    throw Error(ErrorCode::kInvalidArgument,
                label + " face box must be at least 8x8 pixels and overlap the " +
                    std::to_string(width) + "x" + std::to_string(height) + " image");
  }
}

std::string no_face_message(const std::string& label) {
  return "no face found in the " + label +
         "; supply its 68 landmarks (or a face box) to process it anyway";
}

}  // namespace

struct FaceAnalyzer::Models {
  dlib::shape_predictor predictor;
  std::vector<Point2> mean_shape;  // the predictor's start shape, in its unit box
  std::unique_ptr<detail::MeshModels> mesh;
  CanonicalMesh canonical;
  double load_ms = 0.0;
};

CanonicalMesh load_canonical_mesh() {
  const std::filesystem::path path = core::asset_path("facemesh_coords");
  const auto bad = [&](const std::string& why) {
    return Error(ErrorCode::kAssetMissing,
                 path.string() + ": " + why + "; run deploy/install_assets.sh again");
  };
  nlohmann::json json;
  try {
    std::ifstream in(path);
    json = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw bad(std::string("not valid JSON (") + e.what() + ")");
  }
  CanonicalMesh mesh;
  try {
    for (const auto& uv : json.at("uv468")) mesh.uv.push_back({uv.at(0), uv.at(1)});
    const auto& tri = json.at("tri468");
    for (size_t i = 0; i + 2 < tri.size(); i += 3) {
      mesh.triangles.push_back({tri[i].get<int>(), tri[i + 1].get<int>(), tri[i + 2].get<int>()});
    }
    const auto& vtx = json.at("vtx68");
    if (vtx.size() != 68) throw bad("vtx68 must have 68 entries");
    for (int i = 0; i < 68; ++i) mesh.vtx68[i] = vtx[i].get<int>();
  } catch (const nlohmann::json::exception& e) {
    throw bad(std::string("unexpected layout (") + e.what() + ")");
  }
  const auto in_range = [](int v) { return v >= 0 && v < 468; };
  bool ok = mesh.uv.size() == 468 && !mesh.triangles.empty() &&
            std::all_of(mesh.vtx68.begin(), mesh.vtx68.end(), in_range);
  for (const auto& t : mesh.triangles) ok = ok && std::all_of(t.begin(), t.end(), in_range);
  if (!ok) throw bad("expected 468 uv, triangles and vtx68 indexing 468 vertices");
  return mesh;
}

FaceAnalyzer::FaceAnalyzer() : models_(std::make_unique<Models>()) {}
FaceAnalyzer::~FaceAnalyzer() = default;

std::shared_ptr<const FaceAnalyzer> FaceAnalyzer::load() {
  const auto start = Clock::now();
  auto analyzer = std::make_shared<FaceAnalyzer>();
  Models& m = *analyzer->models_;
  const std::filesystem::path predictor = core::asset_path("dlib_landmarks68");
  try {
    dlib::deserialize(predictor.string()) >> m.predictor;
    // The file starts with the format version and the start shape (dlib's serialize order).
    std::ifstream in(predictor, std::ios::binary);
    int version = 0;
    dlib::matrix<float, 0, 1> start;
    dlib::deserialize(version, in);
    dlib::deserialize(start, in);
    if (start.size() != 2 * 68) throw std::runtime_error("not a 68-point predictor");
    for (int i = 0; i < 68; ++i) m.mean_shape.push_back({start(2 * i), start(2 * i + 1)});
  } catch (const std::exception& e) {
    throw Error(ErrorCode::kAssetMissing, predictor.string() + ": cannot be read (" + e.what() +
                                              "); run deploy/install_assets.sh again");
  }
  m.mesh = std::make_unique<detail::MeshModels>();
  m.canonical = load_canonical_mesh();
  hog_detector();  // builds this thread's detector now, so it counts as loading
  m.load_ms = ms_since(start);
  return analyzer;
}

std::shared_ptr<const FaceAnalyzer> FaceAnalyzer::shared() {
  // A failed load is retried on the next call (the assets may be installed meanwhile).
  static std::mutex mutex;
  static std::shared_ptr<const FaceAnalyzer> instance;
  std::lock_guard<std::mutex> lock(mutex);
  if (!instance) instance = load();
  return instance;
}

const CanonicalMesh& FaceAnalyzer::canonical() const {
  return models_->canonical;
}
double FaceAnalyzer::load_ms() const {
  return models_->load_ms;
}

std::vector<Detection> FaceAnalyzer::detect_dlib(const cv::Mat& bgr) const {
  check_bgr(bgr, "image");
  cv::Mat gray;
  cv::cvtColor(bgr, gray, cv::COLOR_BGR2GRAY);
  double to_original = 1.0;
  const int long_side = std::max(gray.cols, gray.rows);
  if (long_side > kHogMaxSide) {
    to_original = double(long_side) / kHogMaxSide;
    cv::resize(gray, gray, cv::Size(), 1 / to_original, 1 / to_original, cv::INTER_AREA);
  }
  dlib::array2d<unsigned char> image;
  dlib::assign_image(image, dlib::cv_image<unsigned char>(gray));
  std::vector<Detection> out = run_hog(image, to_original);
  if (out.empty() && std::max(gray.cols, gray.rows) < kHogUpsampleBelow) {
    dlib::pyramid_up(image);
    out = run_hog(image, to_original / 2);
  }
  sort_largest_first(out);
  return out;
}

std::vector<Detection> FaceAnalyzer::detect_blazeface(const cv::Mat& bgr) const {
  check_bgr(bgr, "image");
  std::vector<Detection> out = models_->mesh->blazeface(bgr, kBlazefaceMinScore);
  if (out.empty()) {
    const int pad = int(std::lround((kBlazefaceZoomOut - 1) / 2 * std::max(bgr.cols, bgr.rows)));
    cv::Mat canvas;
    cv::copyMakeBorder(bgr, canvas, pad, pad, pad, pad, cv::BORDER_CONSTANT, cv::Scalar::all(0));
    out = models_->mesh->blazeface(canvas, kBlazefaceMinScore);
    for (Detection& d : out) d.box.x -= pad, d.box.y -= pad;
  }
  sort_largest_first(out);
  return out;
}

Landmarks68 FaceAnalyzer::dlib_landmarks(const cv::Mat& bgr, const FaceBox& box) const {
  check_bgr(bgr, "image");
  const dlib::cv_image<dlib::bgr_pixel> image(bgr);
  const dlib::rectangle rect(std::lround(box.x), std::lround(box.y),
                             std::lround(box.x + box.width) - 1,
                             std::lround(box.y + box.height) - 1);
  const dlib::full_object_detection shape = models_->predictor(image, rect);
  Landmarks68 points(shape.num_parts());
  for (unsigned long i = 0; i < shape.num_parts(); ++i) {
    points[i] = {double(shape.part(i).x()), double(shape.part(i).y())};
  }
  return points;
}

namespace {

// dlib's predictor on a warped image that holds its unit box, `scale` pixels a side,
// kRefineMargin sides from the corner. Points in warped pixels.
std::vector<Point2> predict_warped(const dlib::shape_predictor& predictor, const cv::Mat& warped,
                                   double scale) {
  const long lo = std::lround(kRefineMargin * scale), hi = std::lround((1 + kRefineMargin) * scale);
  const dlib::full_object_detection shape =
      predictor(dlib::cv_image<dlib::bgr_pixel>(warped), dlib::rectangle(lo, lo, hi - 1, hi - 1));
  std::vector<Point2> points(shape.num_parts());
  for (unsigned long i = 0; i < shape.num_parts(); ++i) {
    points[i] = {double(shape.part(i).x()), double(shape.part(i).y())};
  }
  return points;
}

}  // namespace

Landmarks68 FaceAnalyzer::refine_landmarks(const cv::Mat& bgr, const Landmarks68& start) const {
  check_bgr(bgr, "image");
  if (start.size() != 68) {
    throw Error(ErrorCode::kInvalidArgument, "landmark refinement needs 68 starting points");
  }
  const std::vector<Point2>& mean = models_->mean_shape;
  std::vector<Point2> points(start.begin(), start.end());
  // dlib's regression trees only move a shape a little from where they start, so exaggerated
  // faces (caricatures, cartoons) keep a normal face's proportions. Warp the image so that the
  // current estimate lands on the predictor's start shape, predict there and map back: the
  // predictor sees a near-normal face and only corrects what is left. Affine warps first (they
  // undo stretch and shear), then a smooth spline (it undoes local exaggeration).
  for (int pass = 0; pass <= kRefineAffinePasses; ++pass) {
    const double scale = spread(points) / spread(mean);  // image pixels per unit-box side
    const int side = int(std::lround((1 + 2 * kRefineMargin) * scale));
    if (side < 16) break;  // a face this small gives dlib nothing to work with
    std::vector<Point2> target(mean.size());
    for (size_t i = 0; i < mean.size(); ++i) {
      target[i] = {(mean[i][0] + kRefineMargin) * scale, (mean[i][1] + kRefineMargin) * scale};
    }
    cv::Mat warped;
    if (pass < kRefineAffinePasses) {
      const cv::Matx23d to_image = fit_affine(target, points);
      cv::warpAffine(bgr, warped, cv::Mat(to_image), cv::Size(side, side),
                     cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
      const std::vector<Point2> found = predict_warped(models_->predictor, warped, scale);
      for (size_t i = 0; i < points.size(); ++i) points[i] = apply(to_image, found[i]);
      continue;
    }
    // The spline works in unit-box coordinates so that its smoothing does not depend on size.
    std::vector<Point2> unit(mean.size());
    for (size_t i = 0; i < mean.size(); ++i) unit[i] = {target[i][0] / scale, target[i][1] / scale};
    const ThinPlateSpline to_image(unit, points, kRefineTpsSmoothing);
    const int cells = (side + kTpsGridStep - 1) / kTpsGridStep + 1;
    cv::Mat grid_x(cells, cells, CV_32F), grid_y(cells, cells, CV_32F);
    for (int y = 0; y < cells; ++y) {
      for (int x = 0; x < cells; ++x) {
        const Point2 p = to_image({x * kTpsGridStep / scale, y * kTpsGridStep / scale});
        grid_x.at<float>(y, x) = float(p[0]), grid_y.at<float>(y, x) = float(p[1]);
      }
    }
    cv::Mat map_x(side, side, CV_32F), map_y(side, side, CV_32F);
    for (int y = 0; y < side; ++y) {  // bilinear between grid nodes
      for (int x = 0; x < side; ++x) {
        const int gx = x / kTpsGridStep, gy = y / kTpsGridStep;
        const float fx = float(x % kTpsGridStep) / kTpsGridStep;
        const float fy = float(y % kTpsGridStep) / kTpsGridStep;
        const auto lerp = [&](const cv::Mat& g) {
          const float top = g.at<float>(gy, gx) * (1 - fx) + g.at<float>(gy, gx + 1) * fx;
          const float bottom =
              g.at<float>(gy + 1, gx) * (1 - fx) + g.at<float>(gy + 1, gx + 1) * fx;
          return top * (1 - fy) + bottom * fy;
        };
        map_x.at<float>(y, x) = lerp(grid_x), map_y.at<float>(y, x) = lerp(grid_y);
      }
    }
    cv::remap(bgr, warped, map_x, map_y, cv::INTER_LINEAR, cv::BORDER_REPLICATE);
    const std::vector<Point2> found = predict_warped(models_->predictor, warped, scale);
    for (size_t i = 0; i < points.size(); ++i) {
      points[i] = to_image({found[i][0] / scale, found[i][1] / scale});
    }
  }
  return Landmarks68(points.begin(), points.end());
}

namespace {

// Runs the mesh on `crop`, maps its points to image pixels (z scaled like x and y); the model's
// face flag goes to `confidence` when given.
Mesh468 mesh_in_image(const detail::MeshModels& models, const cv::Mat& bgr, const Crop& crop,
                      double* confidence = nullptr) {
  const cv::Matx23d to_image = crop.to_image();
  const detail::MeshCrop raw = models.facemesh(bgr, to_image);
  if (confidence) *confidence = raw.confidence;
  const double scale = crop.side / detail::kMeshInput;
  Mesh468 mesh(raw.points.size());
  for (size_t i = 0; i < raw.points.size(); ++i) {
    const Point3& p = raw.points[i];
    mesh[i] = {to_image(0, 0) * p[0] + to_image(0, 1) * p[1] + to_image(0, 2),
               to_image(1, 0) * p[0] + to_image(1, 1) * p[1] + to_image(1, 2), p[2] * scale};
  }
  return mesh;
}

// One refinement: the crop MediaPipe's tracker derives from the previous mesh, levelled by the
// eye corners, then the mesh again on it.
Mesh468 refine_mesh(const detail::MeshModels& models, const cv::Mat& bgr, const Mesh468& first,
                    double* confidence = nullptr) {
  const std::vector<Point2> xy = xy_of(first);
  const Crop crop = crop_around(xy, xy[kMeshRightEyeOuter], xy[kMeshLeftEyeOuter], kMeshCropScale);
  return mesh_in_image(models, bgr, crop, confidence);
}

}  // namespace

Mesh468 FaceAnalyzer::face_mesh(const cv::Mat& bgr, const FaceBox& box) const {
  check_bgr(bgr, "image");
  Crop crop;
  crop.cx = box.x + box.width / 2;
  crop.cy = box.y + box.height / 2;
  crop.side = kBlazefaceCropScale * std::max(box.width, box.height);
  return refine_mesh(*models_->mesh, bgr, mesh_in_image(*models_->mesh, bgr, crop));
}

Mesh468 FaceAnalyzer::face_mesh_from_landmarks(const cv::Mat& bgr,
                                               const Landmarks68& landmarks) const {
  check_bgr(bgr, "image");
  const std::vector<Point2> points(landmarks.begin(), landmarks.end());
  const Crop crop = crop_around(points, points[36], points[45], kLandmarkCropScale);
  return refine_mesh(*models_->mesh, bgr, mesh_in_image(*models_->mesh, bgr, crop));
}

Mesh468 FaceAnalyzer::track_mesh(const cv::Mat& bgr, const Mesh468& previous,
                                 double* confidence) const {
  check_bgr(bgr, "image");
  if (previous.size() != 468) {
    throw Error(ErrorCode::kInvalidArgument, "face tracking needs the previous 468-point mesh");
  }
  return refine_mesh(*models_->mesh, bgr, previous, confidence);
}

Landmarks68 FaceAnalyzer::mesh_to_landmarks68(const Mesh468& mesh) const {
  const auto& vtx = models_->canonical.vtx68;
  Landmarks68 points(68);
  for (int i = 0; i < 68; ++i) points[i] = {mesh[vtx[i]][0], mesh[vtx[i]][1]};
  // dlib's jaw points 0-16 lie on the visible silhouette, while VTX68's jaw vertices are fixed on
  // the mesh and slide inside the outline as the head turns: push each outward from the face
  // centre onto the outline (convex hull) of the projected mesh.
  std::vector<cv::Point2f> all, hull;
  for (const Point3& p : mesh) all.emplace_back(float(p[0]), float(p[1]));
  cv::convexHull(all, hull);
  Point2 centre{0, 0};
  for (int i : {36, 45, 48, 54})
    centre = {centre[0] + points[i][0] / 4, centre[1] + points[i][1] / 4};
  for (int i = 0; i <= 16; ++i) {
    const Point2 dir{points[i][0] - centre[0], points[i][1] - centre[1]};
    const double t = ray_exit(hull, centre, dir);
    if (t > 1.0) points[i] = {centre[0] + t * dir[0], centre[1] + t * dir[1]};
  }
  return points;
}

FaceResult FaceAnalyzer::analyze(const cv::Mat& bgr, const FaceOptions& options) const {
  check_bgr(bgr, options.label);
  FaceResult result;
  Face& face = result.face;
  const auto time = [](double& slot, auto&& work) {
    const auto start = Clock::now();
    work();
    slot += ms_since(start);
  };
  if (options.box) check_box(*options.box, bgr.cols, bgr.rows, options.label);

  if (options.landmarks) {
    check_landmarks(*options.landmarks, bgr.cols, bgr.rows, options.label);
    face.landmarks68 = *options.landmarks;
    face.box = options.box ? *options.box
                           : bounding_box({face.landmarks68.begin(), face.landmarks68.end()});
    face.detector = "supplied";
    face.score = 1.0;
    result.faces_found = 1;
    if (options.with_mesh) {
      time(result.timings.mesh_ms,
           [&] { face.mesh468 = face_mesh_from_landmarks(bgr, face.landmarks68); });
    }
    return result;
  }

  std::vector<Detection> detections;
  std::string found_by;
  if (options.box) {
    detections.push_back({*options.box, 1.0});
    found_by = "box_hint";
  } else {
    // BlazeFace first: it finds faces on artworks too, and it ignores the face-like prints
    // (a mission patch) HOG fires on. HOG is the fallback where BlazeFace sees nothing.
    if (options.method != Method::kDlib) {
      time(result.timings.detection_ms, [&] { detections = detect_blazeface(bgr); });
      found_by = "blazeface";
    }
    if (detections.empty() && options.method != Method::kBlazeface) {
      time(result.timings.detection_ms, [&] { detections = detect_dlib(bgr); });
      found_by = "dlib_hog";
    }
  }
  if (detections.empty()) throw Error(ErrorCode::kNoFace, no_face_message(options.label));
  result.faces_found = int(detections.size());
  face.box = detections.front().box;
  face.score = detections.front().score;

  if (found_by == "blazeface") {
    time(result.timings.mesh_ms, [&] { face.mesh468 = face_mesh(bgr, face.box); });
    time(result.timings.landmarks_ms,
         [&] { face.landmarks68 = mesh_to_landmarks68(face.mesh468); });
    face.detector = "blazeface+facemesh";
    if (options.method == Method::kAuto) {
      time(result.timings.landmarks_ms,
           [&] { face.landmarks68 = refine_landmarks(bgr, face.landmarks68); });
      face.detector += "+dlib68";
    }
    return result;
  }
  time(result.timings.landmarks_ms, [&] { face.landmarks68 = dlib_landmarks(bgr, face.box); });
  face.detector = found_by + "+dlib68";
  if (options.with_mesh) {
    time(result.timings.mesh_ms,
         [&] { face.mesh468 = face_mesh_from_landmarks(bgr, face.landmarks68); });
  }
  return result;
}

double normalised_mean_error(const Landmarks68& points, const Landmarks68& reference, int first,
                             int last) {
  if (points.size() != 68 || reference.size() != 68) {
    throw Error(ErrorCode::kInvalidArgument, "normalised mean error needs two sets of 68 points");
  }
  if (first < 0 || first >= last || last > 68) {
    throw Error(ErrorCode::kInvalidArgument, "normalised mean error: bad point range");
  }
  const double ocular =
      std::hypot(reference[45][0] - reference[36][0], reference[45][1] - reference[36][1]);
  if (!(ocular > 0)) throw Error(ErrorCode::kInvalidArgument, "reference eye corners coincide");
  double sum = 0.0;
  for (int i = first; i < last; ++i) {
    sum += std::hypot(points[i][0] - reference[i][0], points[i][1] - reference[i][1]);
  }
  return sum / (last - first) / ocular;
}

Landmarks68 read_landmarks_txt(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kInvalidArgument, "cannot read landmarks file " + path);
  Landmarks68 points;
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    double x = 0, y = 0;
    if (!(fields >> x >> y)) {
      if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
      throw Error(ErrorCode::kInvalidArgument,
                  path + ": expected lines \"x y\", got \"" + line + "\"");
    }
    points.push_back({x, y});
  }
  if (points.size() != 68) {
    throw Error(ErrorCode::kInvalidArgument,
                path + ": expected 68 points, got " + std::to_string(points.size()));
  }
  return points;
}

void check_landmarks(const Landmarks68& landmarks, int width, int height,
                     const std::string& label) {
  if (landmarks.size() != 68) {
    throw Error(ErrorCode::kInvalidArgument, label + " landmarks: expected 68 [x, y] points, got " +
                                                 std::to_string(landmarks.size()));
  }
  // Artworks crop faces tightly; allow points a quarter of the image outside it.
  const double mx = 0.25 * width, my = 0.25 * height;
  for (size_t i = 0; i < landmarks.size(); ++i) {
    const auto& p = landmarks[i];
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || p[0] < -mx || p[0] > width + mx ||
        p[1] < -my || p[1] > height + my) {
      throw Error(ErrorCode::kInvalidArgument, label + " landmarks: point " + std::to_string(i) +
                                                   " lies outside the " + std::to_string(width) +
                                                   "x" + std::to_string(height) + " image");
    }
  }
  const double ocular =
      std::hypot(landmarks[45][0] - landmarks[36][0], landmarks[45][1] - landmarks[36][1]);
  if (ocular < 2) {
    throw Error(ErrorCode::kInvalidArgument,
                label + " landmarks: the outer eye corners (36, 45) coincide");
  }
}

}  // namespace p3d::face
