#include "pipeline/job.h"

#include <algorithm>
#include <chrono>
#include <memory>
#include <numeric>

#include <spdlog/spdlog.h>

#include "pipeline/artifact_writer.h"
#include "pipeline/core/assets.h"
#include "pipeline/core/image_io.h"
#include "pipeline/core/timing.h"
#include "pipeline/core/video_io.h"
#include "pipeline/export/glb_writer.h"
#include "pipeline/face/face_detector.h"
#include "pipeline/face/head_pose.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/geometry/pose_refinement.h"
#include "pipeline/likeness_floor.h"
#include "pipeline/portrait/portrait_bust.h"
#include "pipeline/portrait/portrait_stage.h"
#include "pipeline/reenactment/driving_track.h"
#include "pipeline/reenactment/motion.h"
#include "pipeline/reenactment/mouth_interior.h"
#include "pipeline/reenactment/reenactment_clip.h"
#include "pipeline/result_views.h"
#include "pipeline/scoring/descriptors.h"
#include "pipeline/texture/texture_stage.h"
#include "pipeline/translation/landmark_translator.h"
#include "proto/error.h"

namespace p3d::pipeline {
namespace {

using core::seconds_since;
using nlohmann::json;

// Share of the job's progress bar each stage covers (the texture's end without a portrait and
// with one).
constexpr double kGeometryEnd = 0.1;
constexpr double kTextureEnd = 0.95;
constexpr double kTextureEndBeforePortrait = 0.8;
// Side of the pictures a client watches a job by: big enough for a page, small enough that
// encoding one costs a few milliseconds.
constexpr int kPictureSide = 384;

void check_canceled(const std::atomic<bool>& cancel) {
  if (cancel.load()) throw Error(ErrorCode::kCanceled, "job canceled");
}

json face_json(const geometry::FaceFound& face, const cv::Mat& image) {
  return {{"image", {{"width", image.cols}, {"height", image.rows}}},
          {"landmarks", face.landmarks},
          {"pose", face::head_pose_json(face.pose)},
          {"frontal_landmarks", face.frontal},
          {"detector", face.detector},
          {"faces_found", face.faces_found}};
}

// The scores `portrait3d eval` measures results by: a texture on the job's mesh, its frontal
// render against the content photo's identity and the artwork's style. The references are
// computed once per job.
class ResultScorer {
 public:
  ResultScorer(const cv::Mat& content, const cv::Mat& style, const geometry::GeometryResult& geo)
      : mesh_(geo.mesh),
        identity_(scoring::content_identity(content, geo.content_mesh)),
        style_(scoring::artwork_style(style, geo.style.landmarks)) {}

  json score(const cv::Mat& texture) const {
    const ResultView frontal =
        render_result_view(mesh_, texture, "frontal", 0, 0, scoring::kScoreSize);
    const scoring::Scores s = scoring::score(
        scoring::describe_render(frontal.image, frontal.coverage), identity_, style_);
    return {{"identity_cosine", s.identity_cosine}, {"style_distance", s.style_distance}};
  }

  // The content photo's identity descriptor, which results are compared with.
  const std::vector<float>& identity() const { return identity_; }

  // The whole portrait: its face's identity against the photo's, its whole picture's style
  // against the whole artwork's (and the photo's, for comparison), its landmarks' NME.
  json score_portrait(const portrait::PortraitResult& p, const cv::Mat& content,
                      const cv::Mat& style) const {
    const portrait::PortraitDescriptors d =
        portrait::describe_portrait(p.image, p.face_mesh, p.target_landmarks);
    const std::vector<float> artwork = scoring::image_style(style);
    json j = {{"identity_cosine", scoring::cosine_similarity(d.identity, identity_)},
              {"style_distance", -scoring::style_similarity(d.style, artwork)},
              {"photo_style_distance",
               -scoring::style_similarity(scoring::image_style(content), artwork)}};
    if (d.landmark_nme) {
      j["landmark_nme"] = *d.landmark_nme;
    } else {
      j["landmark_error"] = d.landmark_error;
    }
    return j;
  }

 private:
  const render::Mesh& mesh_;
  std::vector<float> identity_, style_;
};

// Side of the reenactment clip's frames.
constexpr int kClipHeight = 256;

// A driving video read and its face tracked: first in a job, so that a bad video fails it
// before the texture stage.
struct Driving {
  core::Video video;
  reenactment::DrivingTrack track;
};

Driving read_driving(const std::filesystem::path& path, const VideoLimits& limits,
                     const std::function<void(int, int)>& progress,
                     const std::atomic<bool>& cancel) {
  Driving d{core::read_video_file(path, "driving video", limits), {}};
  d.track = reenactment::track_driving_video(d.video, progress, &cancel);
  return d;
}

// The rig animated by a driving video: model.glb with its morph targets and animations, the
// clip written as reenactment.webm, and the record for result.json. `texture` is the stylized
// one; the animated model and the clip show the mouth's inside (mouth_interior.h).
json animate(const reenactment::Rig& rig, const cv::Mat& texture, const Driving& driving,
             ArtifactWriter& writer) {
  reenactment::Motion motion = reenactment::build_motion(rig, driving.track);
  const reenactment::TrackedFrame& neutral = driving.track.tracked.at(motion.neutral);
  const geometry::PoseRefinement look = geometry::refine_head_pose(
      *face::FaceAnalyzer::shared(), driving.video.frames.at(neutral.index), neutral.mesh);
  reenactment::add_neutral_missed_yaw(motion, look.pose.yaw_deg - look.initial.yaw_deg);
  const reenactment::MouthInterior interior = reenactment::add_mouth_interior(rig.mesh);
  const cv::Mat animated_texture = reenactment::paint_mouth_interior(texture);
  exporter::GlbOptions glb;
  glb.targets = motion.targets;
  for (exporter::MorphTarget& target : glb.targets) {
    target.displacement = interior.extend(target.displacement);
  }
  glb.animations = reenactment::motion_animations(motion);
  writer.bytes("model.glb", exporter::glb_bytes(interior.mesh, animated_texture, glb));
  // The encoder writes a file: a scratch name beside the artifacts, then published whole.
  const std::filesystem::path scratch = writer.scratch_path("reenactment.webm");
  const int width = reenactment::write_reenactment_clip(rig, interior, animated_texture, motion,
                                                        driving.video, scratch, kClipHeight);
  writer.publish_file(scratch, "reenactment.webm");
  json record = motion.summary();
  record["fps"] = driving.video.fps;
  record["frames"] = driving.track.frames;
  record["frames_without_face"] =
      driving.track.frames - static_cast<int>(driving.track.tracked.size());
  record["redetections"] = driving.track.redetections;
  record["neutral_frame"] = motion.frames[motion.neutral];
  record["clip"] = {{"file", "reenactment.webm"},
                    {"codec", "vp8"},
                    {"width", width},
                    {"height", kClipHeight},
                    {"head", "the right-most height x height square"}};
  return record;
}

json skipped(const Error& e) {
  return {{"skipped", {{"code", error_code_name(e.code())}, {"message", e.what()}}}};
}

// The bust of a made portrait: portrait.glb and, with views, portrait_views.png. A bust that
// cannot be made is recorded as skipped; only a cancel goes on up.
json make_bust(const portrait::PortraitResult& made, const geometry::GeometryResult& geo,
               const cv::Mat& content, const cv::Mat& style, bool write_views, int view_size,
               ArtifactWriter& writer) {
  try {
    const portrait::BustResult bust = portrait::build_bust(made, geo);
    exporter::GlbOptions glb;
    glb.face_size_m = bust.size_m;
    glb.name = "portrait3d bust";
    writer.bytes("portrait.glb", exporter::glb_bytes(bust.mesh, bust.texture, glb));
    json record = portrait::bust_summary(bust);
    record["file"] = "portrait.glb";
    if (write_views) {
      writer.png(
          "portrait_views.png",
          contact_sheet(content, style, render_result_views(bust.mesh, bust.texture, view_size)));
      record["views"] = "portrait_views.png";
    }
    return record;
  } catch (const Error& e) {
    if (e.code() == ErrorCode::kCanceled) throw;
    spdlog::warn("bust skipped: {}", e.what());
    return skipped(e);
  }
}

json scoring_error(const Error& e) {
  spdlog::warn("scoring failed: {}", e.what());
  return {{"code", error_code_name(e.code())}, {"message", e.what()}};
}

}  // namespace

JobOutcome run_stylize(const JobInput& input, const StylizeExtras& extras,
                       const ProgressFn& progress, const std::atomic<bool>& cancel) {
  const JobParams& params = input.params;
  texture::TextureStageOptions tex_options =
      texture::job_texture_options(params, extras.feature_net);
  tex_options.detail_levels = extras.detail_levels;
  tex_options.precision = extras.precision;
  tex_options.identity_weight = extras.identity_weight;
  tex_options.Check();
  JobOutcome outcome;
  ArtifactWriter writer(input.output_dir);
  JobProgress live;  // every report carries the pictures written so far
  const auto report = [&](const std::string& stage, int step, int steps, double fraction) {
    live.stage = stage;
    live.step = step;
    live.steps = steps;
    live.fraction = fraction;
    if (progress) progress(live);
  };
  // A picture for a client to watch the job by, announced with the next report. Drawing and
  // writing them is timed as stage_seconds.pictures (README: under 3 % of a job).
  double picture_seconds = 0;
  const auto show = [&](const std::string& name, const cv::Mat& image) {
    writer.png(name, image);
    auto shown = std::find_if(live.pictures.begin(), live.pictures.end(),
                              [&](const LivePicture& p) { return p.name == name; });
    if (shown == live.pictures.end()) shown = live.pictures.insert(shown, LivePicture{name});
    shown->version = ++live.pictures_written;
  };

  // Geometry: landmarks, translation, deformation, canonical texture.
  const double texture_end = params.portrait ? kTextureEndBeforePortrait : kTextureEnd;
  auto start = std::chrono::steady_clock::now();
  const cv::Mat content = core::read_image_file(input.content_image, "content image");
  const cv::Mat style = core::read_image_file(input.style_image, "style image");
  std::optional<Driving> driving;
  if (!input.driving_video.empty()) {
    driving = read_driving(
        input.driving_video, input.driving_limits,
        [&](int done, int total) { report("tracking", done, total, 0.0); }, cancel);
    outcome.stage_seconds["tracking"] = seconds_since(start);
    start = std::chrono::steady_clock::now();
  }
  const geometry::GeometryOptions geo_options =
      geometry::job_geometry_options(params, tex_options.texture_size);
  const geometry::GeometryResult geo = geometry::run_geometry(
      content, style, geo_options,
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
  start = std::chrono::steady_clock::now();
  show("landmarks_content.png",
       draw_landmarks(content, geo.content.landmarks, &geo.translated, kPictureSide));
  show("landmarks_style.png", draw_landmarks(style, geo.style.landmarks, nullptr, kPictureSide));
  picture_seconds += seconds_since(start);
  report(live.stage, live.step, live.steps, kGeometryEnd);
  check_canceled(cancel);

  // Scoring never fails a finished job: an error is recorded instead.
  json scores = {{"method", scoring::kDescriptorNote}};
  std::unique_ptr<ResultScorer> scorer;
  start = std::chrono::steady_clock::now();
  try {
    scorer = std::make_unique<ResultScorer>(content, style, geo);
  } catch (const Error& e) {
    scores["error"] = scoring_error(e);
  }
  double scoring_seconds = seconds_since(start);

  // Texture: multi-view STROTSS optimisation of the canonical texture, scored and previewed as
  // it goes, both from the same snapshots.
  const int score_every = scorer ? extras.score_every : 0;
  if (score_every > 0) scores["curve"] = json::array();
  const auto due = [&](int every, int iteration) {
    return every > 0 && (iteration % every == 0 || iteration == tex_options.iterations);
  };
  texture::TextureSnapshotFn snapshot;
  if (score_every > 0 || extras.preview_every > 0) {
    tex_options.snapshot_every = std::gcd(score_every, extras.preview_every);
    snapshot = [&](int iteration, const cv::Mat& texture) {
      if (due(score_every, iteration)) {
        const auto t0 = std::chrono::steady_clock::now();
        try {
          json point = scorer->score(texture);
          point["iteration"] = iteration;
          scores["curve"].push_back(point);
        } catch (const Error& e) {
          scores["error"] = scoring_error(e);
        }
        scoring_seconds += seconds_since(t0);
      }
      if (due(extras.preview_every, iteration)) {
        const auto t0 = std::chrono::steady_clock::now();
        show("preview.png",
             render_result_view(geo.mesh, texture, "frontal", 0, 0, kPictureSide).image);
        picture_seconds += seconds_since(t0);
      }
    };
  }
  const double scoring_before = scoring_seconds, pictures_before = picture_seconds;
  start = std::chrono::steady_clock::now();
  const texture::TextureStageResult tex = texture::run_texture_stage(
      geo.mesh, geo.texture, style, geo.style.landmarks, tex_options,
      [&](int iteration, int total) {
        report("texture", iteration, total,
               kGeometryEnd + (texture_end - kGeometryEnd) * iteration / std::max(1, total));
      },
      &cancel, snapshot);
  // The curve's scoring and the previews ran inside the texture stage; they are counted apart.
  outcome.stage_seconds["texture"] = seconds_since(start) - (scoring_seconds - scoring_before) -
                                     (picture_seconds - pictures_before);
  check_canceled(cancel);

  // The likeness floor: where the style took too much of the person, the photo's features come
  // back. It needs the scorer's reference; without one the texture stays as stylized.
  cv::Mat texture = tex.texture;
  json likeness_record = {{"floor", params.likeness_floor}};
  if (params.likeness_floor > 0) {
    start = std::chrono::steady_clock::now();
    try {
      if (!scorer) throw Error(ErrorCode::kInternal, "likeness floor: no scoring reference");
      const KeptLikeness kept = keep_likeness(geo.mesh, tex.texture, geo.texture,
                                              scorer->identity(), params.likeness_floor);
      texture = kept.texture;
      likeness_record = likeness_floor_json(kept.report);
    } catch (const Error& e) {
      likeness_record["error"] = scoring_error(e);
    }
    outcome.stage_seconds["likeness_floor"] = seconds_since(start);
  }

  // The whole portrait and its bust. Neither fails the job: a skipped one says why in
  // result.json.
  json portrait_record, bust_record;
  if (params.portrait) {
    start = std::chrono::steady_clock::now();
    try {
      const portrait::PortraitOptions options =
          portrait::job_portrait_options(params, extras.feature_net, extras.precision);
      const portrait::PortraitResult made = portrait::run_portrait(
          content, style, geo, texture, options,
          [&](int iteration, int total) {
            report("portrait", iteration, total,
                   texture_end + (kTextureEnd - texture_end) * iteration / std::max(1, total));
          },
          &cancel);
      writer.png("portrait.png", made.image);
      portrait_record = portrait::portrait_summary(made, options);
      portrait_record["file"] = "portrait.png";
      outcome.stage_seconds["portrait"] = seconds_since(start);
      if (scorer) {
        const auto t0 = std::chrono::steady_clock::now();
        try {
          portrait_record["scores"] = scorer->score_portrait(made, content, style);
        } catch (const Error& e) {
          portrait_record["scores"] = {{"error", scoring_error(e)}};
        }
        scoring_seconds += seconds_since(t0);
      }
      if (params.bust) {
        const auto t0 = std::chrono::steady_clock::now();
        bust_record = make_bust(made, geo, content, style, extras.write_views,
                                std::max(256, tex_options.view_size), writer);
        outcome.stage_seconds["bust"] = seconds_since(t0);
      }
    } catch (const Error& e) {
      if (e.code() == ErrorCode::kCanceled) throw;
      spdlog::warn("portrait skipped: {}", e.what());
      portrait_record = skipped(e);
      if (params.bust)
        bust_record = skipped(Error(ErrorCode::kInvalidArgument, "bust: no portrait"));
      outcome.stage_seconds["portrait"] = seconds_since(start);
    }
  } else if (params.bust) {
    bust_record = skipped(Error(ErrorCode::kInvalidArgument, "bust: needs the portrait"));
  }

  // Export: the model, its texture, rendered views and the records.
  start = std::chrono::steady_clock::now();
  report("export", 0, 1, kTextureEnd);
  // What animating the result needs, kept so that it can be animated again later.
  const reenactment::Rig rig{geo.mesh, geo.content_mesh_canonical.vertices, geo.content.pose.scale,
                             geo_options.subdivisions};
  writer.json_file("rig.json", reenactment::rig_to_json(rig));
  json reenactment_record;
  if (driving) {
    const auto t0 = std::chrono::steady_clock::now();
    reenactment_record = animate(rig, texture, *driving, writer);
    outcome.stage_seconds["animation"] = seconds_since(t0);
  } else {
    writer.bytes("model.glb", exporter::glb_bytes(geo.mesh, texture));
  }
  writer.png("texture.png", texture);
  json views = json::array();
  if (extras.write_views) {
    const std::vector<ResultView> rendered =
        render_result_views(geo.mesh, texture, std::max(256, tex_options.view_size));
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
  if (scorer) {
    try {
      scores["result"] = scorer->score(texture);
      scores["photo_texture"] = scorer->score(geo.texture);
    } catch (const Error& e) {
      scores["error"] = scoring_error(e);
    }
  }
  outcome.stage_seconds["scoring"] = scoring_seconds + seconds_since(start);
  outcome.stage_seconds["pictures"] = picture_seconds;

  json result = {
      {"params", job_params_to_json(params)},
      {"seed", params.seed},
      {"assets", core::asset_sources()},
      {"geometry", geometry::geometry_summary(geo)},
      {"views", views},
      {"stage_seconds", outcome.stage_seconds},
      {"scores", scores},
      {"pictures", {{"written", live.pictures_written}, {"preview_every", extras.preview_every}}},
  };
  if (driving) result["reenactment"] = reenactment_record;
  if (params.portrait) result["portrait"] = portrait_record;
  if (params.bust) result["bust"] = bust_record;
  json& tex_json = result["texture"] = texture::texture_options_json(tex_options);
  tex_json["feature_net"] = tex.feature_net;
  tex_json["precision"] = tex.precision;
  tex_json["detail_levels"] = tex.detail_levels;  // resolved
  tex_json["texels_per_pixel"] = tex.texels_per_pixel;
  tex_json["identity_term"] = {{"loss_weight", tex.identity_loss_weight},
                               {"views", tex.identity_views},
                               {"every", tex.identity_every}};
  tex_json["likeness_floor"] = likeness_record;
  tex_json["seconds"] = {{"views", tex.view_seconds},
                         {"style_features", tex.style_seconds},
                         {"optimize", tex.optimize_seconds},
                         {"optimize_parts",
                          {{"render", tex.optimize_parts.render},
                           {"features", tex.optimize_parts.features},
                           {"loss", tex.optimize_parts.loss},
                           {"backward", tex.optimize_parts.backward},
                           {"step", tex.optimize_parts.step},
                           {"identity", tex.optimize_parts.identity}}}};
  writer.json_file("result.json", result);
  outcome.artifacts = writer.written();
  report("export", 1, 1, 1.0);
  return outcome;
}

JobOutcome run_animation(const JobInput& input, const ProgressFn& progress,
                         const std::atomic<bool>& cancel) {
  JobOutcome outcome;
  ArtifactWriter writer(input.output_dir);
  const auto report = [&](const std::string& stage, int step, int steps, double fraction) {
    JobProgress p;
    p.stage = stage, p.step = step, p.steps = steps, p.fraction = fraction;
    if (progress) progress(p);
  };
  auto start = std::chrono::steady_clock::now();
  if (input.driving_video.empty()) {
    throw Error(ErrorCode::kInvalidArgument, "driving: an animation needs a driving video");
  }
  const reenactment::Rig rig = reenactment::rig_from_json(
      json::parse(core::read_file_bytes(input.rig, "rig.json"), nullptr, false));
  const cv::Mat texture = core::read_image_file(input.texture, "texture.png");
  const Driving driving = read_driving(
      input.driving_video, input.driving_limits,
      [&](int done, int total) { report("tracking", done, total, 0.8 * done / total); }, cancel);
  outcome.stage_seconds["tracking"] = seconds_since(start);
  check_canceled(cancel);
  start = std::chrono::steady_clock::now();
  report("export", 0, 1, 0.8);
  const json record = animate(rig, texture, driving, writer);
  outcome.stage_seconds["animation"] = seconds_since(start);
  writer.json_file("animation.json", {{"reenactment", record},
                                      {"stage_seconds", outcome.stage_seconds},
                                      {"assets", core::asset_sources()}});
  outcome.artifacts = writer.written();
  report("export", 1, 1, 1.0);
  return outcome;
}

JobOutcome run_job(const JobInput& input, const ProgressFn& progress,
                   const std::atomic<bool>& cancel) {
  if (!input.rig.empty()) return run_animation(input, progress, cancel);
  return run_stylize(input, StylizeExtras{}, progress, cancel);
}

void warm_up() {
  core::verify_all_assets();
  face::FaceAnalyzer::shared();
  translation::LandmarkTranslator translator;
  spdlog::info("pipeline models loaded");
}

}  // namespace p3d::pipeline
