#include "pipeline/face/mesh_models.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "pipeline/core/assets.h"
#include "pipeline/tfjs/graph_model.h"
#include "proto/error.h"

namespace p3d::face::detail {
namespace {

constexpr double kNmsIou = 0.3;

// BlazeFace's SSD anchors for a square input: strides input/16 and input/8 with 2 and 6
// anchors per cell, in input pixels (as the MediaPipe model was trained).
std::vector<std::array<float, 2>> make_anchors(int input) {
  const int strides[2] = {input / 16, input / 8};
  const int per_cell[2] = {2, 6};
  std::vector<std::array<float, 2>> anchors;
  for (int level = 0; level < 2; ++level) {
    const int stride = strides[level];
    const int cells = (input + stride - 1) / stride;
    for (int y = 0; y < cells; ++y) {
      for (int x = 0; x < cells; ++x) {
        for (int n = 0; n < per_cell[level]; ++n) {
          anchors.push_back({float(stride * (x + 0.5)), float(stride * (y + 0.5))});
        }
      }
    }
  }
  return anchors;
}

// 8-bit BGR image -> float NHWC RGB tensor scaled to [lo, hi].
torch::Tensor to_input(const cv::Mat& bgr, double lo, double hi) {
  cv::Mat rgb;
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  cv::Mat scaled;
  rgb.convertTo(scaled, CV_32FC3, (hi - lo) / 255.0, lo);
  return torch::from_blob(scaled.data, {1, scaled.rows, scaled.cols, 3}, torch::kFloat32).clone();
}

torch::Tensor output_with_last_dim(const std::map<std::string, torch::Tensor>& outputs,
                                   int64_t last, const char* what) {
  for (const auto& entry : outputs) {
    if (entry.second.size(-1) == last) return entry.second.reshape({-1}).contiguous();
  }
  throw Error(ErrorCode::kInternal, std::string("facemesh model has no ") + what + " output");
}

// Intersection over union of two boxes, 0 when they do not overlap.
double box_iou(const FaceBox& a, const FaceBox& b) {
  const double x0 = std::max(a.x, b.x), y0 = std::max(a.y, b.y);
  const double x1 = std::min(a.x + a.width, b.x + b.width);
  const double y1 = std::min(a.y + a.height, b.y + b.height);
  const double inter = std::max(0.0, x1 - x0) * std::max(0.0, y1 - y0);
  const double uni = a.width * a.height + b.width * b.height - inter;
  return uni > 0 ? inter / uni : 0.0;
}

}  // namespace

MeshModels::MeshModels()
    : blazeface_(tfjs::GraphModel::load(core::asset_path("blazeface_json"))),
      facemesh_(tfjs::GraphModel::load(core::asset_path("facemesh_json"))),
      anchors_(make_anchors(kBlazefaceInput)) {}

MeshModels::~MeshModels() = default;

std::vector<Detection> MeshModels::blazeface(const cv::Mat& bgr, double min_score) const {
  // Letterbox onto a square so faces keep their aspect ratio.
  const int side = std::max(bgr.cols, bgr.rows);
  const int pad_x = (side - bgr.cols) / 2, pad_y = (side - bgr.rows) / 2;
  cv::Mat square(side, side, CV_8UC3, cv::Scalar::all(0));
  bgr.copyTo(square(cv::Rect(pad_x, pad_y, bgr.cols, bgr.rows)));
  cv::Mat small;
  cv::resize(square, small, cv::Size(kBlazefaceInput, kBlazefaceInput), 0, 0,
             side > kBlazefaceInput ? cv::INTER_AREA : cv::INTER_LINEAR);

  torch::NoGradGuard no_grad;
  // The converted model has four heads (its userDefinedMetadata signature; the graph has other
  // sinks): scores and regressors for the 16x16 grid (512 anchors) and for the 8x8 grid (384
  // anchors). Order them as the anchors are ordered.
  const auto outputs = blazeface_->run({{blazeface_->input_names().at(0), to_input(small, -1, 1)}},
                                       {"Identity", "Identity_1", "Identity_2", "Identity_3"});
  torch::Tensor scores[2], boxes[2];
  for (const auto& entry : outputs) {
    const torch::Tensor t = entry.second.reshape({-1, entry.second.size(-1)});
    const int level = t.size(0) == 512 ? 0 : t.size(0) == 384 ? 1 : -1;
    if (level < 0) {
      throw Error(ErrorCode::kInternal, "blazeface: unexpected output " + entry.first + " of " +
                                            std::to_string(t.numel()) + " values");
    }
    (t.size(1) == 1 ? scores : boxes)[level] = t;
  }
  const torch::Tensor logits = torch::cat({scores[0], scores[1]}).reshape({-1}).contiguous();
  const torch::Tensor regress = torch::cat({boxes[0], boxes[1]}).contiguous();
  if (logits.size(0) != int64_t(anchors_.size()) || regress.size(1) < 5) {
    throw Error(ErrorCode::kInternal, "blazeface: " + std::to_string(logits.size(0)) +
                                          " scores and " + std::to_string(regress.size(1)) +
                                          " regressors for " + std::to_string(anchors_.size()) +
                                          " anchors");
  }
  const float* logit = logits.data_ptr<float>();
  const float* reg = regress.data_ptr<float>();
  const int64_t stride = regress.size(1);
  const double to_image = double(side) / kBlazefaceInput;

  std::vector<Detection> candidates;
  for (size_t i = 0; i < anchors_.size(); ++i) {
    const double score = 1.0 / (1.0 + std::exp(-double(logit[i])));
    if (score < min_score) continue;
    const float* r = reg + i * stride;
    const double cx = r[0] + anchors_[i][0], cy = r[1] + anchors_[i][1];
    const double w = r[2], h = r[3];
    if (!(w > 0 && h > 0)) continue;
    Detection d;
    d.box = {(cx - w / 2) * to_image - pad_x, (cy - h / 2) * to_image - pad_y, w * to_image,
             h * to_image};
    d.score = score;
    candidates.push_back(d);
  }
  std::sort(candidates.begin(), candidates.end(),
            [](const Detection& a, const Detection& b) { return a.score > b.score; });
  std::vector<Detection> kept;
  for (const Detection& c : candidates) {
    const bool overlaps = std::any_of(kept.begin(), kept.end(), [&](const Detection& k) {
      return box_iou(k.box, c.box) > kNmsIou;
    });
    if (!overlaps) kept.push_back(c);
  }
  return kept;
}

MeshCrop MeshModels::facemesh(const cv::Mat& bgr, const cv::Matx23d& crop_to_image) const {
  // warpAffine samples dst(u, v) at M * (u, v, 1); fold in the half-pixel of the crop centres.
  cv::Matx23d m = crop_to_image;
  m(0, 2) += 0.5 * (m(0, 0) + m(0, 1));
  m(1, 2) += 0.5 * (m(1, 0) + m(1, 1));
  cv::Mat crop;
  cv::warpAffine(bgr, crop, cv::Mat(m), cv::Size(kMeshInput, kMeshInput),
                 cv::INTER_LINEAR | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);

  torch::NoGradGuard no_grad;
  const auto outputs = facemesh_->run({{facemesh_->input_names().at(0), to_input(crop, 0, 1)}});
  const torch::Tensor mesh = output_with_last_dim(outputs, 1404, "mesh");
  const torch::Tensor flag = output_with_last_dim(outputs, 1, "face flag");
  MeshCrop out;
  const float* p = mesh.data_ptr<float>();
  out.points.resize(468);
  for (int i = 0; i < 468; ++i) out.points[i] = {p[3 * i], p[3 * i + 1], p[3 * i + 2]};
  out.confidence = flag.data_ptr<float>()[0];
  return out;
}

}  // namespace p3d::face::detail

namespace p3d::face {

std::vector<float> identity_descriptor(const cv::Mat& face) {
  constexpr int kInput = 224;
  if (face.empty() || face.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "identity descriptor: expected an 8-bit BGR image");
  }
  static const std::shared_ptr<const tfjs::GraphModel> model = [] {
    core::asset_path("faceres_bin");  // verifies the weights the graph reads from beside it
    return tfjs::GraphModel::load(core::asset_path("faceres_json"));
  }();
  cv::Mat input;
  cv::resize(face, input, cv::Size(kInput, kInput), 0, 0,
             face.cols > kInput ? cv::INTER_AREA : cv::INTER_LINEAR);
  torch::NoGradGuard no_grad;
  const std::string output = "global_pooling/Mean";
  const torch::Tensor descriptor =
      model->run({{model->input_names().at(0), detail::to_input(input, 0, 255)}}, {output})
          .at(output)
          .reshape({-1})
          .contiguous();
  if (descriptor.numel() != 1024) {
    throw Error(ErrorCode::kInternal,
                "faceres: expected a 1024-d descriptor, got " + std::to_string(descriptor.numel()));
  }
  const float* d = descriptor.data_ptr<float>();
  return std::vector<float>(d, d + descriptor.numel());
}

}  // namespace p3d::face
