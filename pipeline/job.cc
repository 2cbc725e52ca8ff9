#include "pipeline/job.h"

#include <chrono>

#include <spdlog/spdlog.h>

#include "pipeline/artifact_writer.h"
#include "pipeline/core/assets.h"
#include "pipeline/core/image_io.h"
#include "pipeline/core/timing.h"
#include "pipeline/export/glb_writer.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/result_views.h"
#include "pipeline/scoring/descriptors.h"
#include "pipeline/texture/texture_stage.h"
#include "pipeline/translation/landmark_translator.h"
#include "proto/error.h"

namespace p3d::pipeline {
namespace {

using core::seconds_since;
using nlohmann::json;

// Share of the job's progress bar each stage covers.
constexpr double kGeometryEnd = 0.1;
constexpr double kTextureEnd = 0.95;

void check_canceled(const std::atomic<bool>& cancel) {
  if (cancel.load()) throw Error(ErrorCode::kCanceled, "job canceled");
}

json face_json(const geometry::FaceFound& face, const cv::Mat& image) {
  return {{"image", {{"width", image.cols}, {"height", image.rows}}},
          {"landmarks", face.landmarks},
          {"detector", face.detector},
          {"faces_found", face.faces_found}};
}

// The scores `portrait3d eval` measures results by, for the result and, as the scale they are
// read on, for the mesh with the photo's own texture. Scoring never fails a finished job: an
// error is recorded instead.
json result_scores(const cv::Mat& content, const cv::Mat& style,
                   const geometry::GeometryResult& geo, const cv::Mat& stylized) {
  json scores = {{"method", scoring::kDescriptorNote}};
  try {
    const std::vector<float> identity = scoring::content_identity(content, geo.content_mesh);
    const std::vector<float> style_reference = scoring::artwork_style(style, geo.style.landmarks);
    for (const auto& [key, texture] :
         {std::pair{"result", &stylized}, {"photo_texture", &geo.texture}}) {
      const ResultView frontal =
          render_result_view(geo.mesh, *texture, "frontal", 0, 0, scoring::kScoreSize);
      const scoring::Scores s = scoring::score(
          scoring::describe_render(frontal.image, frontal.coverage), identity, style_reference);
      scores[key] = {{"identity_cosine", s.identity_cosine}, {"style_distance", s.style_distance}};
    }
  } catch (const Error& e) {
    spdlog::warn("scoring failed: {}", e.what());
    scores["error"] = {{"code", error_code_name(e.code())}, {"message", e.what()}};
  }
  return scores;
}

}  // namespace

JobOutcome run_stylize(const JobInput& input, const StylizeExtras& extras,
                       const ProgressFn& progress, const std::atomic<bool>& cancel) {
  const JobParams& params = input.params;
  const texture::TextureStageOptions tex_options =
      texture::job_texture_options(params, extras.feature_net);
  const auto report = [&](const std::string& stage, int step, int steps, double fraction) {
    if (progress) progress({stage, step, steps, fraction});
  };
  JobOutcome outcome;
  ArtifactWriter writer(input.output_dir);

  // Geometry: landmarks, translation, deformation, canonical texture.
  auto start = std::chrono::steady_clock::now();
  const cv::Mat content = core::read_image_file(input.content_image, "content image");
  const cv::Mat style = core::read_image_file(input.style_image, "style image");
  const geometry::GeometryResult geo = geometry::run_geometry(
      content, style, geometry::job_geometry_options(params, tex_options.texture_size),
      [&](const geometry::StepTime&, int done, int total) {
        report("geometry", done, total, kGeometryEnd * done / total);
      },
      &cancel);
  outcome.stage_seconds["geometry"] = seconds_since(start);
  writer.png("texture_content.png", geo.texture);
  writer.json_file("landmarks.json",
                   {{"content", face_json(geo.content, content)},
                    {"style", face_json(geo.style, style)},
                    {"translated",
                     {{"image", {{"width", content.cols}, {"height", content.rows}}},
                      {"landmarks", geo.translated},
                      {"method", geo.translation},
                      {"scale", params.geometry_scale}}}});
  check_canceled(cancel);

  // Texture: multi-view STROTSS optimisation of the canonical texture.
  start = std::chrono::steady_clock::now();
  const texture::TextureStageResult tex = texture::run_texture_stage(
      geo.mesh, geo.texture, style, geo.style.landmarks, tex_options,
      [&](int iteration, int total) {
        report("texture", iteration, total,
               kGeometryEnd + (kTextureEnd - kGeometryEnd) * iteration / std::max(1, total));
      },
      &cancel);
  outcome.stage_seconds["texture"] = seconds_since(start);
  check_canceled(cancel);

  // Export: the model, its texture, rendered views and the records.
  start = std::chrono::steady_clock::now();
  report("export", 0, 1, kTextureEnd);
  writer.bytes("model.glb", exporter::glb_bytes(geo.mesh, tex.texture));
  writer.png("texture.png", tex.texture);
  json views = json::array();
  if (extras.write_views) {
    const std::vector<ResultView> rendered =
        render_result_views(geo.mesh, tex.texture, std::max(256, tex_options.view_size));
    for (size_t i = 0; i < rendered.size(); ++i) {
      const std::string name = "views/" + std::to_string(i) + ".png";
      writer.png(name, rendered[i].image);
      views.push_back({{"file", name},
                       {"name", rendered[i].name},
                       {"yaw_deg", rendered[i].yaw_deg},
                       {"pitch_deg", rendered[i].pitch_deg}});
    }
    writer.png("views.png", contact_sheet(content, style, rendered));
  }
  outcome.stage_seconds["export"] = seconds_since(start);
  start = std::chrono::steady_clock::now();
  const json scores = result_scores(content, style, geo, tex.texture);
  outcome.stage_seconds["scoring"] = seconds_since(start);

  json result = {
      {"params", job_params_to_json(params)},
      {"seed", params.seed},
      {"assets", core::asset_sources()},
      {"geometry", geometry::geometry_summary(geo)},
      {"views", views},
      {"stage_seconds", outcome.stage_seconds},
      {"scores", scores},
  };
  json& tex_json = result["texture"] = texture::texture_options_json(tex_options);
  tex_json["feature_net"] = tex.feature_net;
  tex_json["seconds"] = {{"views", tex.view_seconds},
                         {"style_features", tex.style_seconds},
                         {"optimize", tex.optimize_seconds},
                         {"optimize_parts",
                          {{"render", tex.optimize_parts.render},
                           {"features", tex.optimize_parts.features},
                           {"loss", tex.optimize_parts.loss},
                           {"backward", tex.optimize_parts.backward},
                           {"step", tex.optimize_parts.step}}}};
  writer.json_file("result.json", result);
  outcome.artifacts = writer.written();
  report("export", 1, 1, 1.0);
  return outcome;
}

JobOutcome run_job(const JobInput& input, const ProgressFn& progress,
                   const std::atomic<bool>& cancel) {
  return run_stylize(input, StylizeExtras{}, progress, cancel);
}

void warm_up() {
  core::verify_all_assets();
  face::FaceAnalyzer::shared();
  translation::LandmarkTranslator translator;
  spdlog::info("pipeline models loaded");
}

}  // namespace p3d::pipeline
