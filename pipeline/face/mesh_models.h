#pragma once
// BlazeFace and the MediaPipe face mesh (TF.js graph models) behind a torch-free interface, so
// only mesh_models.cc pays for the torch headers (it also runs faceres for
// face::identity_descriptor). Internal to p3d_face.

#include <array>
#include <memory>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/face/face_detector.h"

namespace p3d::tfjs {
class GraphModel;
}

namespace p3d::face::detail {

// Sides of the square model inputs.
constexpr int kMeshInput = 192;
constexpr int kBlazefaceInput = 256;

struct MeshCrop {
  std::vector<Point3> points;  // 468 points in crop pixels (z in the same units)
  double confidence = 0.0;     // the model's face flag, 0..1
};

class MeshModels {
 public:
  MeshModels();  // loads assets blazeface_json and facemesh_json
  ~MeshModels();

  // Faces with probability >= min_score after non-maximum suppression, highest score first.
  // Boxes are BlazeFace's tight face boxes in image pixels.
  std::vector<Detection> blazeface(const cv::Mat& bgr, double min_score) const;

  // Runs the mesh on the kMeshInput^2 crop whose pixel (u, v) centre samples the image at
  // crop_to_image * (u + 0.5, v + 0.5, 1).
  MeshCrop facemesh(const cv::Mat& bgr, const cv::Matx23d& crop_to_image) const;

 private:
  std::shared_ptr<const tfjs::GraphModel> blazeface_;
  std::shared_ptr<const tfjs::GraphModel> facemesh_;
  std::vector<std::array<float, 2>> anchors_;
};

}  // namespace p3d::face::detail
