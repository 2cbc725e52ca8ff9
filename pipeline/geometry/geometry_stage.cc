#include "pipeline/geometry/geometry_stage.h"

#include <chrono>
#include <map>
#include <memory>
#include <mutex>
#include <utility>

#include "pipeline/face/face_detector.h"
#include "pipeline/face/mirror.h"
#include "pipeline/geometry/canonical_texture.h"
#include "pipeline/geometry/face_topology.h"
#include "pipeline/geometry/head_frame.h"
#include "pipeline/geometry/laplacian_deformer.h"
#include "pipeline/geometry/pose_refinement.h"
#include "pipeline/translation/landmark_translator.h"
#include "pipeline/translation/mouth_order.h"
#include "proto/error.h"

namespace p3d::geometry {
namespace {

// What depends only on the topology and the options, built on first use and shared by every
// later request: the subdivision map and the deformer with its factorisation.
struct DenseTopology {
  FaceTopology topology;
  Subdivision subdivision;
  std::mutex deformer_mutex;  // set_handles() changes the factorisation
  std::map<double, std::unique_ptr<LaplacianDeformer>> deformers;  // by alpha
};

DenseTopology& dense_topology(int rounds) {
  static std::mutex mutex;
  static std::map<int, std::unique_ptr<DenseTopology>> cache;
  std::lock_guard<std::mutex> lock(mutex);
  std::unique_ptr<DenseTopology>& entry = cache[rounds];
  if (!entry) {
    auto built = std::make_unique<DenseTopology>();
    built->topology = load_face_topology();
    built->subdivision = subdivide(built->topology.faces, kFaceMeshPoints, rounds);
    entry = std::move(built);
  }
  return *entry;
}

std::shared_ptr<const translation::LandmarkTranslator> translator(
    const std::filesystem::path& dir) {
  static std::mutex mutex;
  static std::map<std::filesystem::path, std::shared_ptr<const translation::LandmarkTranslator>>
      cache;
  std::lock_guard<std::mutex> lock(mutex);
  auto& entry = cache[dir];
  if (!entry) entry = std::make_shared<const translation::LandmarkTranslator>(dir);
  return entry;
}

// The face's landmarks, its head pose and the frontalised landmarks, and its mesh in `mesh_out`.
FaceFound to_found(const face::FaceAnalyzer& analyzer, const cv::Mat& image,
                   const face::FaceResult& r, face::Mesh468* mesh_out) {
  const face::Mesh468& mesh = r.face.mesh468;  // analyze_with_mirror always has it
  FaceFound found;
  found.landmarks = r.face.landmarks68;
  const PoseRefinement refined = refine_head_pose(analyzer, image, mesh);
  found.pose = refined.pose;
  found.turn = refined.turn;
  found.mesh_pose = refined.initial;
  found.pose_rounds = refined.rounds;
  found.frontal = frontal_landmarks(analyzer, found.landmarks, mesh, found.turn);
  found.detector = r.face.detector;
  found.faces_found = r.faces_found;
  if (mesh_out) *mesh_out = mesh;
  return found;
}

void check_options(const GeometryOptions& o) {
  auto bad = [](const std::string& m) { throw Error(ErrorCode::kInvalidArgument, m); };
  if (!(o.scale >= 0 && o.scale <= 2)) bad("geometry scale must be in [0, 2]");
  if (o.subdivisions < 0 || o.subdivisions > 3) bad("subdivisions must be in [0, 3]");
  if (!(o.alpha > 0 && o.alpha <= 1e6)) bad("alpha must be in (0, 1e6]");
  if (o.texture_size < 64 || o.texture_size > 4096) bad("texture size must be in [64, 4096]");
}

}  // namespace

GeometryOptions job_geometry_options(const JobParams& params, int texture_size) {
  GeometryOptions options;
  options.scale = params.geometry_scale;
  options.texture_size = texture_size;
  options.content_landmarks = params.content_landmarks;
  options.style_landmarks = params.style_landmarks;
  options.content_box = params.content_box;
  options.style_box = params.style_box;
  return options;
}

GeometryResult run_geometry(const cv::Mat& content, const cv::Mat& style,
                            const GeometryOptions& options, const StepProgressFn& progress,
                            const std::atomic<bool>* cancel) {
  check_options(options);
  if (content.empty() || content.type() != CV_8UC3 || style.empty() || style.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "geometry: images must be 8-bit BGR");
  }
  constexpr int kSteps = 6;
  GeometryResult result;
  auto step = [&](const char* name, auto&& work) {
    if (cancel && cancel->load()) throw Error(ErrorCode::kCanceled, "geometry stage canceled");
    const auto start = std::chrono::steady_clock::now();
    work();
    const std::chrono::duration<double, std::milli> took = std::chrono::steady_clock::now() - start;
    result.timings.push_back({name, took.count()});
    if (progress) progress(result.timings.back(), static_cast<int>(result.timings.size()), kSteps);
  };

  const auto analyzer = face::FaceAnalyzer::shared();
  face::Mesh468 points468;
  step("content_face", [&] {
    face::FaceOptions fo;
    fo.label = "content image";
    fo.with_mesh = true;
    fo.landmarks = options.content_landmarks;
    fo.box = options.content_box;
    result.content =
        to_found(*analyzer, content, face::analyze_with_mirror(*analyzer, content, fo), &points468);
  });
  step("style_face", [&] {
    face::FaceOptions fo;
    fo.label = "style image";
    fo.with_mesh = true;  // its head pose
    fo.landmarks = options.style_landmarks;
    fo.box = options.style_box;
    result.style =
        to_found(*analyzer, style, face::analyze_with_mirror(*analyzer, style, fo), nullptr);
  });
  step("translation", [&] {
    // Between the frontal sets: the artwork's head turn would otherwise become face shape.
    const auto t = translator(options.translation_model_dir);
    if (options.translation == TranslationMethod::kLinear) {
      result.translated_frontal =
          t->translate_linear(result.content.frontal, result.style.frontal, options.scale);
      result.translation = "linear";
    } else {
      result.translated_frontal =
          t->translate(result.content.frontal, result.style.frontal, options.scale);
      result.translation = "network";
    }
    result.mouth_order = translation::keep_mouth_order(result.translated_frontal);
    result.translated =
        face::unfrontalize_displacement(result.content.landmarks, result.content.frontal,
                                        result.translated_frontal, result.content.turn);
  });
  DenseTopology& dense = dense_topology(options.subdivisions);
  step("mesh", [&] {
    const render::Mesh coarse = face_mesh(points468);
    result.content_mesh = dense_face_mesh(dense.subdivision, dense.topology.uv, coarse.vertices);
    result.content_mesh_canonical = dense_face_mesh(
        dense.subdivision, dense.topology.uv, canonical_vertices(coarse, result.content.turn));
    result.landmark_vertices = landmark_vertices(result.content_mesh_canonical,
                                                 dense.topology.vtx68, result.content.frontal);
  });
  step("deformation", [&] {
    const render::Vertices targets =
        landmark_targets(result.content_mesh_canonical, result.landmark_vertices,
                         result.content.frontal, result.translated_frontal);
    result.depth_ratio = depth_ratio(result.content.frontal, result.translated_frontal);
    using Clock = std::chrono::steady_clock;
    auto ms_since = [](Clock::time_point t0) {
      return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
    };
    std::lock_guard<std::mutex> lock(dense.deformer_mutex);
    auto t0 = Clock::now();
    auto& deformer = dense.deformers[options.alpha];
    if (!deformer) {
      deformer = std::make_unique<LaplacianDeformer>(
          dense.subdivision.faces, static_cast<int>(result.content_mesh_canonical.vertices.rows()),
          options.alpha,
          std::vector<int>(dense.topology.vtx68.begin(), dense.topology.vtx68.end()));
    }
    result.deformation_setup_ms = ms_since(t0);
    t0 = Clock::now();
    deformer->set_handles(
        std::vector<int>(result.landmark_vertices.begin(), result.landmark_vertices.end()));
    result.deformation_factor_ms = ms_since(t0);
    t0 = Clock::now();
    result.mesh = result.content_mesh_canonical;
    result.mesh.vertices = deformer->deform(result.content_mesh_canonical.vertices, targets);
    result.deformation_solve_ms = ms_since(t0);
    result.landmark_residual_px =
        landmark_residual(result.mesh.vertices, result.landmark_vertices, targets);
  });
  step("texture", [&] {
    TextureOptions to;
    to.size = options.texture_size;
    CanonicalTexture t = project_texture(result.content_mesh, content, to);
    result.texture = t.texture;
    result.texture_photo_fraction = t.photo_fraction;
    result.texture_mirrored_fraction = t.mirrored_fraction;
    result.texture_rim = t.rim;
  });
  return result;
}

render::Vertices canonical_to_photo(const GeometryResult& result,
                                    const render::Vertices& vertices) {
  return turn_vertices(vertices, result.content.turn, false);
}

render::Vertices photo_to_canonical(const GeometryResult& result,
                                    const render::Vertices& vertices) {
  return turn_vertices(vertices, result.content.turn, true);
}

nlohmann::json geometry_summary(const GeometryResult& r) {
  auto found = [](const FaceFound& f) {
    return nlohmann::json{{"landmarks", f.landmarks},
                          {"pose", face::head_pose_json(f.pose)},
                          {"mesh_pose", face::head_pose_json(f.mesh_pose)},
                          {"turn", face::head_pose_json(f.turn)},
                          {"pose_rounds", f.pose_rounds},
                          {"frontal_landmarks", f.frontal},
                          {"detector", f.detector},
                          {"faces_found", f.faces_found}};
  };
  nlohmann::json timings = nlohmann::json::object();
  double total = 0;
  for (const StepTime& t : r.timings) {
    timings[t.step] = t.ms;
    total += t.ms;
  }
  return {
      {"content", found(r.content)},
      {"style", found(r.style)},
      {"translated",
       {{"landmarks", r.translated},
        {"frontal_landmarks", r.translated_frontal},
        {"method", r.translation},
        {"mouth_order",
         {{"crossed_px", r.mouth_order.crossed_px},
          {"moved_points", r.mouth_order.moved_points}}}}},
      {"mesh",
       {{"vertices", r.mesh.vertices.rows()},
        {"faces", r.mesh.faces.rows()},
        {"landmark_vertices", r.landmark_vertices}}},
      {"deformation",
       {{"landmark_residual_px", r.landmark_residual_px},
        {"depth_ratio", r.depth_ratio},
        {"setup_ms", r.deformation_setup_ms},
        {"factor_ms", r.deformation_factor_ms},
        {"solve_ms", r.deformation_solve_ms}}},
      {"texture",
       {{"size", r.texture.cols},
        {"photo_fraction", r.texture_photo_fraction},
        {"mirrored_fraction", r.texture_mirrored_fraction},
        {"rim",
         {{"texels_refilled", r.texture_rim.dropped},
          {"non_skin_before", r.texture_rim.non_skin_before},
          {"non_skin_after", r.texture_rim.non_skin_after}}}}},
      {"timings_ms", timings},
      {"total_ms", total},
  };
}

}  // namespace p3d::geometry
