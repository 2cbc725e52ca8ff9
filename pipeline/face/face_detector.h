#pragma once
// Face detection, 68 iBUG landmarks and the 468-point face mesh on photos and artworks.
// cv::Mat in, plain structs out; no torch here. Coordinates are image pixels (x right, y down);
// mesh z has the same pixel scale as x and y (smaller = closer to the camera).
//
// Paths, chosen by measurement (see `portrait3d eval-detection`):
//  - "dlib_hog+dlib68": dlib's HOG detector and its 68-point predictor (the paper's baseline;
//    HOG misses most paintings, cartoons and sketches);
//  - "blazeface+facemesh": MediaPipe BlazeFace box, then the face mesh, mapped to the 68 points
//    through the canonical VTX68 table with the jaw moved onto the face silhouette;
//  - "blazeface+facemesh+dlib68" (the default): those mesh points refined by dlib's predictor
//    on the image warped so that they sit on the predictor's mean shape (refine_landmarks).

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "proto/job.h"

namespace p3d::face {

using Point3 = std::array<double, 3>;
using Mesh468 = std::vector<Point3>;

// A detector hit before landmarks: box in image pixels, detector confidence.
struct Detection {
  FaceBox box;
  double score = 0.0;
};

enum class Method {
  kAuto,       // BlazeFace + face mesh + refine_landmarks; dlib HOG + dlib68 where BlazeFace
               // finds no face
  kDlib,       // dlib only (the baseline); kNoFace when HOG finds nothing
  kBlazeface,  // BlazeFace + face mesh only
};

struct FaceOptions {
  std::string label = "image";  // names the image in error messages
  Method method = Method::kAuto;
  bool with_mesh = true;                 // run the face mesh even when dlib gave the 68 points
  std::optional<Landmarks68> landmarks;  // caller's 68 points: used as they are
  std::optional<FaceBox> box;            // caller's face box: replaces detection
};

struct FaceTimings {
  double detection_ms = 0.0;
  double landmarks_ms = 0.0;
  double mesh_ms = 0.0;
};

struct Face {
  FaceBox box;  // the detection box (or the supplied one)
  Landmarks68 landmarks68;
  Mesh468 mesh468;       // empty when with_mesh is false and the mesh was not needed
  std::string detector;  // "blazeface+facemesh+dlib68", "dlib_hog+dlib68", "supplied", ...
  double score = 0.0;    // detector confidence (HOG score or BlazeFace probability)
};

struct FaceResult {
  Face face;            // the largest face
  int faces_found = 0;  // how many faces the detector saw (1 for supplied landmarks/box)
  FaceTimings timings;
};

// Canonical face-mesh data (asset facemesh_coords).
struct CanonicalMesh {
  std::vector<std::array<double, 2>> uv;      // 468 texture coordinates
  std::vector<std::array<int, 3>> triangles;  // faces of the 468-vertex mesh
  std::array<int, 68> vtx68{};                // mesh vertex of each iBUG landmark
};

// Loads and checks asset facemesh_coords. Throws p3d::Error(kAssetMissing) when malformed.
CanonicalMesh load_canonical_mesh();

// The models of both paths, loaded once. All methods are const and safe to call from several
// threads at once (dlib's HOG detector, which keeps scratch state, is per thread).
class FaceAnalyzer {
 public:
  // The process-wide instance, loaded on first use. Throws p3d::Error(kAssetMissing).
  static std::shared_ptr<const FaceAnalyzer> shared();
  static std::shared_ptr<const FaceAnalyzer> load();

  // The whole path for one image (8-bit BGR). Throws p3d::Error(kNoFace) naming
  // options.label and suggesting supplied landmarks; kInvalidArgument for bad supplied data.
  FaceResult analyze(const cv::Mat& bgr, const FaceOptions& options = {}) const;

  // The parts, for evaluation and tests. Detections are sorted largest first.
  std::vector<Detection> detect_dlib(const cv::Mat& bgr) const;
  std::vector<Detection> detect_blazeface(const cv::Mat& bgr) const;
  Landmarks68 dlib_landmarks(const cv::Mat& bgr, const FaceBox& box) const;
  // Mesh from a crop around `box` (a BlazeFace-style face box), refined once from its own
  // points and levelled so the eyes are horizontal.
  Mesh468 face_mesh(const cv::Mat& bgr, const FaceBox& box) const;
  // Mesh from 68 known landmarks (the crop is derived from them).
  Mesh468 face_mesh_from_landmarks(const cv::Mat& bgr, const Landmarks68& landmarks) const;
  // Mesh of the next video frame in one pass, from the crop MediaPipe's tracker derives from
  // the previous frame's mesh; the model's face flag (0..1, low when the face is lost) goes to
  // `confidence` when given.
  Mesh468 track_mesh(const cv::Mat& bgr, const Mesh468& previous,
                     double* confidence = nullptr) const;
  // 68 iBUG points from the mesh (VTX68, jaw on the silhouette).
  Landmarks68 mesh_to_landmarks68(const Mesh468& mesh) const;
  // 68 points re-predicted by dlib on the image warped so that `start` lands on dlib's mean
  // shape: twice by an affine map, then once by a smooth thin-plate spline. Starting from mesh
  // points this lowers the error on caricatures, whose proportions dlib alone keeps too normal.
  Landmarks68 refine_landmarks(const cv::Mat& bgr, const Landmarks68& start) const;

  const CanonicalMesh& canonical() const;
  double load_ms() const;  // time the models took to load

  FaceAnalyzer();
  ~FaceAnalyzer();
  FaceAnalyzer(const FaceAnalyzer&) = delete;
  FaceAnalyzer& operator=(const FaceAnalyzer&) = delete;

 private:
  struct Models;
  std::unique_ptr<Models> models_;
};

// Identity embedding of a face: the 1024-d descriptor (output global_pooling/Mean) of the
// faceres model of @vladmandic/human (HSE-FaceRes, asset faceres_json), by whose cosine human
// compares faces. `face` is an 8-bit BGR crop that frames the face as human's input does (the
// face filling most of a square); it is resized to the model's 224 x 224 and fed as RGB in
// [0, 255], as human's faceres.ts scales it. The model loads once per process; thread-safe.
// Throws p3d::Error(kInvalidArgument) for another image type, kAssetMissing without the model.
std::vector<float> identity_descriptor(const cv::Mat& face);

// Normalised mean error: mean distance of the points [first, last) / distance of the outer eye
// corners (36, 45) of the reference. Throws p3d::Error(kInvalidArgument) unless both have 68
// points and 0 <= first < last <= 68.
double normalised_mean_error(const Landmarks68& points, const Landmarks68& reference, int first = 0,
                             int last = 68);

// Reads 68 lines "x y". Throws p3d::Error(kInvalidArgument) naming the file.
Landmarks68 read_landmarks_txt(const std::string& path);

// Checks a caller's landmarks: 68 finite points within the image (with a margin).
void check_landmarks(const Landmarks68& landmarks, int width, int height, const std::string& label);

}  // namespace p3d::face
