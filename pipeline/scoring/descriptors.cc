#include "pipeline/scoring/descriptors.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

#include "pipeline/face/face_detector.h"
#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "pipeline/texture/feature_net.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

namespace p3d::scoring {
namespace {

// Early layers see strokes and fine texture; the later ones mostly face parts, which would
// make the score about geometry.
constexpr int kGramLayers = 3;
// Fewer pixels than this in a layer's region give no usable correlation estimate.
constexpr int kMinRegionPixels = 16;

void require(bool ok, const std::string& message) {
  if (!ok) throw Error(ErrorCode::kInvalidArgument, "style descriptor: " + message);
}

// Loaded once per process; features() is const and thread-safe.
const texture::FeatureNet& blazeface_features() {
  static const std::unique_ptr<texture::FeatureNet> net = texture::load_graph_features("blazeface");
  return *net;
}

void append_colour(const cv::Mat& bgr, const cv::Mat& mask, std::vector<float>& out) {
  cv::Mat unit, lab;
  bgr.convertTo(unit, CV_32FC3, 1.0 / 255.0);
  cv::cvtColor(unit, lab, cv::COLOR_BGR2Lab);  // L in [0, 100], a and b about [-128, 127]
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
  int n = 0;
  for (int y = 0; y < lab.rows; ++y) {
    for (int x = 0; x < lab.cols; ++x) {
      if (!mask.at<uint8_t>(y, x)) continue;
      const cv::Vec3f& p = lab.at<cv::Vec3f>(y, x);
      const Eigen::Vector3d v(p[0], p[1], p[2]);
      sum += v;
      outer += v * v.transpose();
      ++n;
    }
  }
  require(n >= kMinRegionPixels, "the face region is too small");
  const Eigen::Vector3d mean = sum / n;
  const Eigen::Matrix3d covariance = outer / n - mean * mean.transpose();
  // The square root keeps the spread in the mean's units, so both weigh alike.
  const Eigen::Matrix3d spread =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(covariance).operatorSqrt();
  for (int i = 0; i < 3; ++i) out.push_back(static_cast<float>(mean(i) / 100.0));
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) out.push_back(static_cast<float>(spread(i, j) / 100.0));
  }
}

void append_grams(const cv::Mat& bgr, const cv::Mat& mask, std::vector<float>& out) {
  torch::NoGradGuard no_grad;
  const std::vector<torch::Tensor> layers =
      blazeface_features().features(texture::bgr_to_tensor(bgr));
  require(layers.size() >= kGramLayers, "the feature network has too few layers");
  cv::Mat region;
  mask.convertTo(region, CV_32F);
  cv::threshold(region, region, 0, 1, cv::THRESH_BINARY);
  for (int l = 0; l < kGramLayers; ++l) {
    const torch::Tensor& f = layers[l];
    const int64_t c = f.size(1), h = f.size(2), w = f.size(3);
    // The region at the layer's resolution: cells mostly inside it.
    cv::Mat small;
    cv::resize(region, small, cv::Size(static_cast<int>(w), static_cast<int>(h)), 0, 0,
               cv::INTER_AREA);
    cv::Mat inside = small > 0.5f;
    const torch::Tensor keep =
        torch::from_blob(inside.data, {h * w}, torch::kUInt8).to(torch::kBool);
    const torch::Tensor columns = f[0].reshape({c, h * w}).index({torch::indexing::Slice(), keep});
    const int64_t n = columns.size(1);
    require(n >= kMinRegionPixels, "the face region is too small at layer " + std::to_string(l));
    torch::Tensor gram = columns.mm(columns.t()) / static_cast<double>(n);
    gram = (gram / gram.norm().clamp_min(1e-12)).contiguous();
    const float* g = gram.data_ptr<float>();
    out.insert(out.end(), g, g + gram.numel());
  }
}

}  // namespace

const char* const kDescriptorNote =
    "identity: cosine of @vladmandic/human faceres descriptors (1024-d, global_pooling/Mean) of "
    "the content photo's face and the frontal render, both framed as the render frames the "
    "mesh (0.9 of 256 px, white outside the mesh); style: Euclidean distance of CIELAB mean and "
    "covariance square root plus unit-norm Gram matrices of BlazeFace's first 3 ReLU layers "
    "over the artwork's landmark hull and the render's coverage";

double cosine_similarity(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size()) {
    throw Error(ErrorCode::kInternal, "cosine_similarity: sizes " + std::to_string(a.size()) +
                                          " and " + std::to_string(b.size()));
  }
  double ab = 0, aa = 0, bb = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    ab += double(a[i]) * b[i];
    aa += double(a[i]) * a[i];
    bb += double(b[i]) * b[i];
  }
  return aa > 0 && bb > 0 ? ab / std::sqrt(aa * bb) : 0.0;
}

std::vector<float> style_descriptor(const cv::Mat& bgr, const cv::Mat& mask) {
  require(!bgr.empty() && bgr.type() == CV_8UC3, "expected an 8-bit BGR image");
  require(mask.type() == CV_8U && mask.size() == bgr.size(),
          "the mask must be CV_8U of the image's size");
  std::vector<float> out;
  append_colour(bgr, mask, out);
  append_grams(bgr, mask, out);
  return out;
}

double style_similarity(const std::vector<float>& a, const std::vector<float>& b) {
  if (a.size() != b.size()) {
    throw Error(ErrorCode::kInternal, "style_similarity: sizes " + std::to_string(a.size()) +
                                          " and " + std::to_string(b.size()));
  }
  double d2 = 0;
  for (size_t i = 0; i < a.size(); ++i) d2 += (double(a[i]) - b[i]) * (double(a[i]) - b[i]);
  return -std::sqrt(d2);
}

cv::Mat frontal_photo_face(const cv::Mat& photo, const render::Mesh& mesh, int size) {
  if (photo.empty() || photo.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "frontal face: expected an 8-bit BGR photo");
  }
  const render::Camera camera = render::orbit_camera(mesh, 0, 0, size, size);
  render::RenderOptions options;
  options.cull_back_faces = true;
  const cv::Mat coverage = render::render(mesh, camera, options).coverage;
  // Yaw and pitch 0 leave the rotation the identity: view = scale * (v - pivot) + offset.
  const double s = camera.scale;
  cv::Mat source = photo;
  double ax = s, ay = s;
  double bx = camera.offset.x() - s * camera.pivot.x(),
         by = camera.offset.y() - s * camera.pivot.y();
  if (s < 1) {
    // Shrink by area first: a bilinear warp alone would alias the photo's fine detail. resize
    // maps x to f (x + 0.5) - 0.5 with f = new size / old size; fold that into the warp.
    cv::resize(photo, source, cv::Size(), s, s, cv::INTER_AREA);
    ax = s * photo.cols / source.cols;
    ay = s * photo.rows / source.rows;
    bx += 0.5 * (ax - s);
    by += 0.5 * (ay - s);
  }
  const cv::Matx23d to_view(ax, 0, bx, 0, ay, by);
  cv::Mat crop;
  cv::warpAffine(source, crop, to_view, cv::Size(size, size), cv::INTER_LINEAR, cv::BORDER_CONSTANT,
                 cv::Scalar::all(255));
  cv::Mat face(size, size, CV_8UC3);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      const float c = coverage.at<float>(y, x);
      const cv::Vec3b& p = crop.at<cv::Vec3b>(y, x);
      for (int k = 0; k < 3; ++k) {
        face.at<cv::Vec3b>(y, x)[k] = cv::saturate_cast<uint8_t>(c * p[k] + (1 - c) * 255.0f);
      }
    }
  }
  return face;
}

std::vector<float> content_identity(const cv::Mat& content, const render::Mesh& content_mesh) {
  return face::identity_descriptor(frontal_photo_face(content, content_mesh, kScoreSize));
}

std::vector<float> artwork_style(const cv::Mat& style, const Landmarks68& style_landmarks) {
  const texture::StyleRegion region =
      texture::style_face_region(style, style_landmarks, kScoreSize);
  return style_descriptor(region.image, region.mask);
}

std::vector<float> image_style(const cv::Mat& bgr) {
  require(!bgr.empty() && bgr.type() == CV_8UC3, "expected an 8-bit BGR image");
  const double s = static_cast<double>(kScoreSize) / std::max(bgr.cols, bgr.rows);
  cv::Mat small;
  cv::resize(bgr, small,
             cv::Size(std::max(1, static_cast<int>(std::lround(bgr.cols * s))),
                      std::max(1, static_cast<int>(std::lround(bgr.rows * s)))),
             0, 0, s < 1 ? cv::INTER_AREA : cv::INTER_LINEAR);
  return style_descriptor(small, cv::Mat(small.size(), CV_8U, cv::Scalar(1)));
}

std::vector<float> render_identity(const cv::Mat& image) {
  return face::identity_descriptor(image);
}

RenderDescriptors describe_render(const cv::Mat& image, const cv::Mat& coverage) {
  cv::Mat region = coverage > 0.5f;
  return {render_identity(image), style_descriptor(image, region / 255)};
}

Scores score(const RenderDescriptors& render, const std::vector<float>& identity,
             const std::vector<float>& style) {
  return {cosine_similarity(render.identity, identity), -style_similarity(render.style, style)};
}

}  // namespace p3d::scoring
