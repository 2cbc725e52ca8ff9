#pragma once
// The geometry stage of a stylization (paper stage 1): landmarks and head pose on both images,
// landmark translation between the frontalised faces, the dense face mesh of the photo turned
// into the canonical head frame, its Laplacian deformation towards the translated landmarks, and
// the canonical texture t_x. Images and options in, a
// GeometryResult out; torch-free, called by the CLI, the job runner and the texture stage.

#include <atomic>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/face/head_pose.h"
#include "pipeline/geometry/face_deformation.h"
#include "pipeline/geometry/rim_fill.h"
#include "pipeline/render/mesh.h"
#include "pipeline/translation/mouth_order.h"
#include "proto/job.h"

namespace p3d::geometry {

enum class TranslationMethod {
  kNetwork,  // the trained landmark translation network
  kLinear,   // the evaluation's linear baseline l_x + k (aligned l_y - mean face)
};

struct GeometryOptions {
  double scale = 1.0;  // k in l_z = l_x + k (translated - l_x), [0, 2]
  // Linear by default: the committed network scores worse than no translation on held-out
  // art (models/translation/README.md); the network stays selectable.
  TranslationMethod translation = TranslationMethod::kLinear;
  std::filesystem::path translation_model_dir;  // empty: the installed models
  int subdivisions = 2;     // Loop rounds over the 468-point mesh: 2 gives 7,152 vertices
  double alpha = 0.1;       // weight of the Laplacian term against the landmark term
  int texture_size = 1024;  // canonical texture side
  std::optional<Landmarks68> content_landmarks;  // the caller's points replace detection
  std::optional<Landmarks68> style_landmarks;
  std::optional<FaceBox> content_box;  // a face box hint replaces the detector's box
  std::optional<FaceBox> style_box;
};

struct FaceFound {
  Landmarks68 landmarks;     // pixels of its own image
  face::HeadPose pose;       // of the head (refine_head_pose)
  face::HeadPose turn;       // what frontalising takes out: all but a pitch (head_frame_turn)
  face::HeadPose mesh_pose;  // the face mesh's own estimate, before refinement
  int pose_rounds = 0;       // corrections the refinement made (PoseRefinement::rounds)
  Landmarks68 frontal;       // the landmarks with the head's turn taken out (frontal_landmarks)
  std::string detector;      // which path produced them ("supplied" for the caller's)
  int faces_found = 0;       // the largest face is used
};

struct StepTime {
  std::string step;  // "content_face", "style_face", "translation", "mesh", "deformation",
                     // "texture"
  double ms = 0;
};

// Frames: the photo's (mesh.h) and the canonical head frame, the photo's frame turned about the
// content head's centre so that the head is frontal and upright (content.turn; the face keeps
// its size and place). Shapes are compared and deformed in the canonical frame, so neither the
// artwork's turn nor the photo's reaches the result.
struct GeometryResult {
  FaceFound content, style;
  Landmarks68 translated_frontal;  // l_z, canonical frame: translation of the frontal sets
  Landmarks68 translated;          // l_z turned back into the photo (for overlays)
  std::string translation;         // "network" or "linear"
  translation::MouthOrderReport mouth_order;  // inner lips the translation crossed, uncrossed
  render::Mesh content_mesh;                  // the photo's dense face mesh, photo frame (mesh.h)
  // The same mesh in the canonical frame, the side the photo hardly sees shaped like the seen
  // one (unseen_side.h).
  render::Mesh content_mesh_canonical;
  render::Mesh
      mesh;  // content_mesh_canonical deformed towards l_z (same faces and UVs): the result
  LandmarkVertices landmark_vertices{};  // vertex of each landmark (jaw on the silhouette)
  double landmark_residual_px = 0;       // largest |projection - target| after the solve
  double depth_ratio = 1;                // landmark depth scale (notes, section 1 item 5)
  // Parts of the deformation step: building the Laplacian and factorising it for the VTX68
  // handles (once per topology and process, 0 when cached), the low-rank update for this
  // photo's jaw vertices, and the solve.
  double deformation_setup_ms = 0, deformation_factor_ms = 0, deformation_solve_ms = 0;
  cv::Mat texture;                       // canonical texture t_x, CV_8UC3 BGR
  double texture_photo_fraction = 0;     // share of the UV chart seen in the photo
  double texture_mirrored_fraction = 0;  // ... filled from the mirror side
  RimReport texture_rim;                 // the rim's non-skin texels, before and after the fill
  std::vector<StepTime> timings;
};

// The options a job runs the stage with: its geometry scale and supplied landmarks and boxes,
// the canonical texture at `texture_size` (the texture stage's size).
GeometryOptions job_geometry_options(const JobParams& params, int texture_size);

// Called after each step with the step's time, the steps done and their total.
using StepProgressFn = std::function<void(const StepTime& step, int done, int total)>;

// Runs the stage on 8-bit BGR images. Throws p3d::Error: kNoFace naming the image (with the
// hint to supply landmarks), kInvalidArgument for bad options or landmarks, kAssetMissing
// when a model is not installed, kCanceled when `cancel` became true between steps.
GeometryResult run_geometry(const cv::Mat& content, const cv::Mat& style,
                            const GeometryOptions& options = {},
                            const StepProgressFn& progress = {},
                            const std::atomic<bool>* cancel = nullptr);

// Vertices of the canonical frame in the photo's frame (content.pose turned back), and back.
render::Vertices canonical_to_photo(const GeometryResult& result, const render::Vertices& vertices);
render::Vertices photo_to_canonical(const GeometryResult& result, const render::Vertices& vertices);

// GeometryResult's numbers (not its images or meshes) as JSON: landmarks, head poses,
// detectors, translation, residual, depth ratio, texture fractions, mesh size and timings.
nlohmann::json geometry_summary(const GeometryResult& result);

}  // namespace p3d::geometry
