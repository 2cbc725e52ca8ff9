#include "pipeline/evaluation/evaluation.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdio>
#include <optional>

#include <opencv2/imgproc.hpp>

#include "pipeline/artifact_writer.h"
#include "pipeline/core/assets.h"
#include "pipeline/core/image_io.h"
#include "pipeline/core/timing.h"
#include "pipeline/evaluation/retrieval.h"
#include "pipeline/geometry/geometry_stage.h"
#include "pipeline/likeness_floor.h"
#include "pipeline/portrait/portrait_bust.h"
#include "pipeline/portrait/portrait_stage.h"
#include "pipeline/result_views.h"
#include "pipeline/scoring/descriptors.h"
#include "pipeline/scoring/recognition_net.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

namespace p3d::evaluation {
namespace {

namespace fs = std::filesystem;
using core::seconds_since;
using nlohmann::json;
using pipeline::ArtifactWriter;
using pipeline::ResultView;
using Clock = std::chrono::steady_clock;

// Choices in a top-1 test: the own reference and the 4 most like it.
constexpr int kChoices = 5;

struct Method {
  const char* key;    // in eval.json
  const char* label;  // in the table and the pictures
};
enum MethodIndex { kGeometryOnly, kFlat, kOurs, kMethodCount };
constexpr std::array<Method, kMethodCount> kMethods = {
    {{"geometry_only", "geometry only"}, {"strotss_2d", "2D STROTSS"}, {"ours", "ours"}}};

// The whole-portrait methods (portrait.png): scored as pictures, their style against the whole
// artwork's and their landmarks against the translated ones.
enum PortraitIndex { kPortraitFlat, kPortrait, kPortraitCount };
constexpr std::array<Method, kPortraitCount> kPortraitMethods = {
    {{"portrait_strotss_2d", "portrait 2D"}, {"portrait", "portrait"}}};
// The bars: the shape reaching the picture, and the bust's frontal area against the
// face mask's.
constexpr double kLandmarkNmeBar = 0.05;
constexpr double kBustCoverageBar = 1.5;
// The likeness bar (issue 21): a method's faceres identity at least this share of the
// geometry-only result's, that is of the photo texture on the same mesh. Ours meets it by the
// job's likeness floor (pipeline/likeness_floor.h) when that is on; each pair records the
// floor's blend.
constexpr double kIdentityRatioBar = 0.9;

const char* const kEvaluationNote =
    "top-1: the own reference among it and the 4 references most similar to it; seconds: "
    "geometry only = the geometry stage, 2D STROTSS and ours = the geometry stage + their "
    "texture stage; identity_check: the same framing scored by a second face recogniser "
    "(dlib's ResNet as @vladmandic/face-api ships it, 128-d) that no loss optimises";

std::string stem(const fs::path& file) {
  return file.stem().string();
}

int find_image(const std::vector<fs::path>& files, const std::string& name, const char* what) {
  for (size_t i = 0; i < files.size(); ++i) {
    if (files[i].filename().string() == name || stem(files[i]) == name) return static_cast<int>(i);
  }
  throw Error(ErrorCode::kInvalidArgument,
              std::string("--pair: no ") + what + " image '" + name + "'");
}

struct PairRun {
  int content = 0, style = 0;
  std::string name;  // <content>__<style>
  json record;
  bool ok = false;
  cv::Mat strip;  // its picture, for eval.png
  std::array<scoring::RenderDescriptors, kMethodCount> methods;
  std::array<std::vector<float>, kMethodCount> checks;  // scoring::recognition_descriptor
  bool with_portrait = false;
  std::array<portrait::PortraitDescriptors, kPortraitCount> portraits;
  std::array<std::vector<float>, kPortraitCount> portrait_checks;
};

ResultView named(ResultView view, const std::string& name) {
  view.name = name;
  return view;
}

// Strips of differing width (the photos' aspect ratios) one under another, on white.
cv::Mat stack(const std::vector<cv::Mat>& strips) {
  int width = 0;
  for (const cv::Mat& s : strips) width = std::max(width, s.cols);
  std::vector<cv::Mat> rows;
  for (const cv::Mat& s : strips) {
    cv::Mat row;
    cv::copyMakeBorder(s, row, 0, 0, 0, width - s.cols, cv::BORDER_CONSTANT, cv::Scalar::all(255));
    rows.push_back(row);
  }
  cv::Mat sheet;
  cv::vconcat(rows, sheet);
  return sheet;
}

// Runs one pair: the stages, the scoring descriptors and its picture. References (the
// content's identity, the artwork's style) are filled on first sight.
void run_pair(PairRun& run, const fs::path& content_file, const fs::path& style_file,
              const geometry::GeometryOptions& geo_options,
              const texture::TextureStageOptions& tex_options, double likeness_floor,
              std::optional<std::vector<float>>& content_identity,
              std::optional<std::vector<float>>& content_check,
              std::optional<std::vector<float>>& style_reference,
              std::optional<std::vector<float>>& whole_style, bool with_2d,
              const std::optional<portrait::PortraitOptions>& portrait_options,
              ArtifactWriter& writer, const EvalLogFn& stage) {
  json seconds;
  stage("geometry");
  auto start = Clock::now();
  const cv::Mat content = core::read_image_file(content_file, "content image");
  const cv::Mat style = core::read_image_file(style_file, "style image");
  const geometry::GeometryResult geo = geometry::run_geometry(content, style, geo_options);
  seconds["geometry"] = seconds_since(start);

  stage("texture (ours)");
  start = Clock::now();
  texture::TextureStageResult ours = texture::run_texture_stage(
      geo.mesh, geo.texture, style, geo.style.landmarks, tex_options, {}, nullptr);
  if (!content_identity) content_identity = scoring::content_identity(content, geo.content_mesh);
  if (likeness_floor > 0) {
    const pipeline::KeptLikeness kept = pipeline::keep_likeness(geo.mesh, ours.texture, geo.texture,
                                                                *content_identity, likeness_floor);
    ours.texture = kept.texture;
    run.record["likeness_floor"] = pipeline::likeness_floor_json(kept.report);
  }
  seconds["texture_ours"] = seconds_since(start);

  cv::Mat flat_texture;  // empty when the 2D baseline does not run
  if (with_2d) {
    stage("texture (2D STROTSS)");
    start = Clock::now();
    texture::TextureStageOptions flat_options = tex_options;
    flat_options.flat = true;
    flat_texture = texture::run_texture_stage(geo.mesh, geo.texture, style, geo.style.landmarks,
                                              flat_options, {}, nullptr)
                       .texture;
    seconds["texture_2d"] = seconds_since(start);
  }

  // The whole portrait, and the plain whole-image STROTSS of the photo to compare it with.
  std::array<portrait::PortraitResult, kPortraitCount> portraits;
  if (portrait_options) {
    stage("portrait (plain whole-image baseline)");
    start = Clock::now();
    portrait::PortraitOptions flat = *portrait_options;
    flat.geometry = false;
    portraits[kPortraitFlat] =
        portrait::run_portrait(content, style, geo, ours.texture, flat, {}, nullptr);
    seconds["portrait_2d"] = seconds_since(start);
    stage("portrait");
    start = Clock::now();
    portraits[kPortrait] =
        portrait::run_portrait(content, style, geo, ours.texture, *portrait_options, {}, nullptr);
    seconds["portrait"] = seconds_since(start);
  }

  stage("scoring");
  start = Clock::now();
  if (!whole_style && portrait_options) whole_style = scoring::image_style(style);
  if (!content_check) {
    content_check = scoring::recognition_descriptor(
        scoring::frontal_photo_face(content, geo.content_mesh, scoring::kScoreSize));
  }
  if (!style_reference) style_reference = scoring::artwork_style(style, geo.style.landmarks);
  std::array<std::vector<ResultView>, kMethodCount> views;
  views[kGeometryOnly] = pipeline::render_result_views(geo.mesh, geo.texture, scoring::kScoreSize);
  if (with_2d) {
    views[kFlat] = pipeline::render_result_views(geo.mesh, flat_texture, scoring::kScoreSize);
  }
  views[kOurs] = pipeline::render_result_views(geo.mesh, ours.texture, scoring::kScoreSize);
  for (int m = 0; m < kMethodCount; ++m) {
    if (views[m].empty()) continue;  // a method that did not run
    const ResultView& frontal = views[m].at(0);
    run.methods[m] = scoring::describe_render(frontal.image, frontal.coverage);
    run.checks[m] = scoring::recognition_descriptor(frontal.image);
  }
  if (portrait_options) {
    run.with_portrait = true;
    for (int m = 0; m < kPortraitCount; ++m) {
      const portrait::PortraitResult& p = portraits[m];
      run.portraits[m] = portrait::describe_portrait(p.image, p.face_mesh, p.target_landmarks);
      run.portrait_checks[m] = scoring::recognition_descriptor(
          scoring::frontal_photo_face(p.image, p.face_mesh, scoring::kScoreSize));
    }
    std::vector<ResultView> sheet;
    for (const auto& [image, label] :
         {std::pair{portraits[kPortraitFlat].image, kPortraitMethods[kPortraitFlat].label},
          std::pair{portraits[kPortrait].start, "warped, head drawn in"},
          std::pair{portraits[kPortrait].image, kPortraitMethods[kPortrait].label}}) {
      ResultView v;
      v.name = label;
      v.image = image;
      sheet.push_back(v);
    }
    const std::string picture = "pairs/" + run.name + "_portrait.png";
    writer.png(picture, pipeline::contact_sheet(content, style, sheet, 384));
    run.record["portrait_picture"] = picture;
    run.record["portrait"] = portrait::portrait_summary(portraits[kPortrait], *portrait_options);
    // The bust of the portrait: its measures (a matte that finds nobody is this pair's record).
    try {
      run.record["bust"] = portrait::bust_summary(portrait::build_bust(portraits[kPortrait], geo));
    } catch (const Error& e) {
      if (e.code() == ErrorCode::kAssetMissing) throw;
      run.record["bust"] = {{"skipped", e.what()}};
    }
    run.record["photo_style_distance"] =
        -scoring::style_similarity(scoring::image_style(content), *whole_style);
  }
  seconds["scoring"] = seconds_since(start);

  // render_result_views: 0 frontal, 1 yaw -30, 4 yaw +30.
  std::vector<ResultView> strip = {named(views[kGeometryOnly][0], kMethods[kGeometryOnly].label)};
  if (with_2d) strip.push_back(named(views[kFlat][0], kMethods[kFlat].label));
  for (const ResultView& v :
       {named(views[kOurs][0], kMethods[kOurs].label), named(views[kOurs][1], "ours yaw -30"),
        named(views[kOurs][4], "ours yaw +30")}) {
    strip.push_back(v);
  }
  const std::string picture = "pairs/" + run.name + ".png";
  run.strip = pipeline::contact_sheet(content, style, strip);
  writer.png(picture, run.strip);
  run.record["picture"] = picture;
  run.record["seconds"] = seconds;
  run.record["feature_net"] = ours.feature_net;
  run.record["precision"] = ours.precision;
  run.record["content_detector"] = geo.content.detector;
  run.record["style_detector"] = geo.style.detector;
  run.ok = true;
}

// The references that have a descriptor, and their similarity matrix.
struct Pool {
  std::vector<int> members;   // indices into the image list
  std::vector<int> position;  // image index -> row in `similarity`, -1 if absent
  SimilarityMatrix similarity;
};

template <typename Similarity>
Pool make_pool(const std::vector<std::optional<std::vector<float>>>& descriptors,
               Similarity similarity) {
  Pool pool;
  pool.position.assign(descriptors.size(), -1);
  for (size_t i = 0; i < descriptors.size(); ++i) {
    if (!descriptors[i]) continue;
    pool.position[i] = static_cast<int>(pool.members.size());
    pool.members.push_back(static_cast<int>(i));
  }
  const size_t n = pool.members.size();
  pool.similarity.assign(n, std::vector<double>(n, 0.0));
  for (size_t a = 0; a < n; ++a) {
    for (size_t b = 0; b < n; ++b) {
      pool.similarity[a][b] =
          similarity(*descriptors[pool.members[a]], *descriptors[pool.members[b]]);
    }
  }
  return pool;
}

// Scores one result against a pool: similarity to its own reference, the choices and the hit.
template <typename Similarity>
json score(const std::vector<float>& result, int own,
           const std::vector<std::optional<std::vector<float>>>& descriptors, const Pool& pool,
           const std::vector<fs::path>& files, Similarity similarity, bool& hit) {
  const int own_row = pool.position.at(own);
  std::vector<double> to_pool;
  for (const int member : pool.members) to_pool.push_back(similarity(result, *descriptors[member]));
  const std::vector<int> choices = top1_choices(own_row, pool.similarity, kChoices);
  hit = top1_hit(own_row, to_pool, choices);
  json named_choices = json::object();
  for (const int c : choices) named_choices[stem(files[pool.members[c]])] = to_pool[c];
  return {{"similarity", to_pool[own_row]}, {"choices", named_choices}, {"top1", hit}};
}

}  // namespace

std::vector<std::pair<int, int>> select_pairs(int contents, int styles, int count) {
  if (contents < 1 || styles < 1) {
    throw Error(ErrorCode::kInvalidArgument, "eval: no content or no style images");
  }
  const int longer = std::max(contents, styles), total = contents * styles;
  if (count == 0) count = total;
  if (count < longer || count > total) {
    throw Error(ErrorCode::kInvalidArgument,
                "--pairs: must be in [" + std::to_string(longer) + ", " + std::to_string(total) +
                    "] for " + std::to_string(contents) + " contents and " +
                    std::to_string(styles) + " styles, so every image is used once at least");
  }
  std::vector<std::pair<int, int>> pairs;
  for (int i = 0; i < count; ++i) {
    const int diagonal = i / longer, j = i % longer;
    if (contents >= styles) {
      pairs.emplace_back(j, (j + diagonal) % styles);
    } else {
      pairs.emplace_back((j + diagonal) % contents, j);
    }
  }
  return pairs;
}

json run_evaluation(const EvalOptions& options, const EvalLogFn& log) {
  const auto start = Clock::now();
  texture::TextureStageOptions tex_options =
      texture::job_texture_options(options.params, options.feature_net);
  tex_options.precision = options.precision;
  tex_options.identity_weight = options.identity_weight;
  tex_options.Check();
  const geometry::GeometryOptions geo_options =
      geometry::job_geometry_options(options.params, tex_options.texture_size);
  const std::vector<fs::path> contents = core::image_files_in(options.content_dir);
  const std::vector<fs::path> styles = core::image_files_in(options.style_dir);
  std::vector<std::pair<int, int>> pairs;
  if (!options.named_pairs.empty()) {
    for (const auto& [c, s] : options.named_pairs) {
      pairs.emplace_back(find_image(contents, c, "content"), find_image(styles, s, "style"));
    }
  } else {
    pairs = select_pairs(static_cast<int>(contents.size()), static_cast<int>(styles.size()),
                         options.pairs);
  }

  ArtifactWriter writer(options.out_dir);
  std::vector<std::optional<std::vector<float>>> identities(contents.size());
  std::vector<std::optional<std::vector<float>>> checks(contents.size());
  std::vector<std::optional<std::vector<float>>> style_descriptors(styles.size());
  std::vector<std::optional<std::vector<float>>> whole_styles(styles.size());
  std::optional<portrait::PortraitOptions> portrait_options;
  if (options.with_portrait) {
    portrait_options =
        portrait::job_portrait_options(options.params, options.feature_net, options.precision);
  }
  std::vector<PairRun> runs;
  for (size_t k = 0; k < pairs.size(); ++k) {
    PairRun run;
    run.content = pairs[k].first;
    run.style = pairs[k].second;
    run.name = stem(contents[run.content]) + "__" + stem(styles[run.style]);
    run.record = {{"content", contents[run.content].filename().string()},
                  {"style", styles[run.style].filename().string()}};
    const std::string prefix = "[eval " + std::to_string(k + 1) + "/" +
                               std::to_string(pairs.size()) + "] " + run.name + ": ";
    const auto say = [&](const std::string& what) {
      if (log) log(prefix + what);
    };
    const auto pair_start = Clock::now();
    try {
      run_pair(run, contents[run.content], styles[run.style], geo_options, tex_options,
               options.params.likeness_floor, identities[run.content], checks[run.content],
               style_descriptors[run.style], whole_styles[run.style], options.with_2d,
               portrait_options, writer, say);
      char took[32];
      std::snprintf(took, sizeof took, "%.1f s", seconds_since(pair_start));
      say(std::string("done in ") + took);
    } catch (const Error& e) {
      // Missing models fail every pair alike; anything else is this pair's input.
      if (e.code() == ErrorCode::kAssetMissing) throw;
      run.record["error"] = {{"code", error_code_name(e.code())}, {"message", e.what()}};
      say(std::string("failed [") + error_code_name(e.code()) + "]: " + e.what());
    }
    runs.push_back(std::move(run));
  }

  const Pool content_pool = make_pool(identities, scoring::cosine_similarity);
  const Pool check_pool = make_pool(checks, scoring::cosine_similarity);
  const Pool style_pool = make_pool(style_descriptors, scoring::style_similarity);
  const Pool whole_style_pool = make_pool(whole_styles, scoring::style_similarity);
  struct PortraitTotals {
    int n = 0, identity_hits = 0, check_hits = 0, style_hits = 0, below_photo = 0, within_2d = 0,
        nme_n = 0, nme_within = 0, busts = 0, bust_covers = 0, seam_within = 0;
    double identity_cos = 0, style_distance = 0, nme = 0, seconds = 0;
  };
  std::array<PortraitTotals, kPortraitCount> portrait_totals;
  struct Totals {
    int n = 0, identity_hits = 0, check_hits = 0, style_hits = 0, above_floor = 0;
    int floor_blended = 0;  // pairs the likeness floor blended the photo back into (ours)
    double identity_cos = 0, check_cos = 0, style_distance = 0, seconds = 0;
    double worst_ratio = 0;  // of identity to the geometry-only result's; 0 before any pair
    std::string worst_pair;
  };
  std::array<Totals, kMethodCount> totals;
  std::vector<cv::Mat> strips;
  json pair_records = json::array();
  for (PairRun& run : runs) {
    if (run.ok) {
      const json& seconds = run.record["seconds"];
      const double geometry = seconds["geometry"];
      const std::array<double, kMethodCount> method_seconds = {
          geometry, geometry + seconds.value("texture_2d", 0.0),
          geometry + seconds["texture_ours"].get<double>()};
      for (int m = 0; m < kMethodCount; ++m) {
        if (m == kFlat && !options.with_2d) continue;
        bool identity_hit = false, check_hit = false, style_hit = false;
        const json identity = score(run.methods[m].identity, run.content, identities, content_pool,
                                    contents, scoring::cosine_similarity, identity_hit);
        const json check = score(run.checks[m], run.content, checks, check_pool, contents,
                                 scoring::cosine_similarity, check_hit);
        const json style = score(run.methods[m].style, run.style, style_descriptors, style_pool,
                                 styles, scoring::style_similarity, style_hit);
        run.record["methods"][kMethods[m].key] = {
            {"identity", identity}, {"identity_check", check}, {"style", style}};
        Totals& t = totals[m];
        if (m != kGeometryOnly) {
          const double ratio =
              identity["similarity"].get<double>() /
              run.record["methods"][kMethods[kGeometryOnly].key]["identity"]["similarity"]
                  .get<double>();
          run.record["methods"][kMethods[m].key]["identity_ratio"] = ratio;
          t.above_floor += ratio >= kIdentityRatioBar;
          if (m == kOurs && run.record.contains("likeness_floor")) {
            t.floor_blended += run.record["likeness_floor"]["blend"].get<double>() > 0;
          }
          if (t.worst_pair.empty() || ratio < t.worst_ratio) {
            t.worst_ratio = ratio;
            t.worst_pair = stem(contents[run.content]) + " x " + stem(styles[run.style]);
          }
        }
        ++t.n;
        t.identity_cos += identity["similarity"].get<double>();
        t.style_distance -= style["similarity"].get<double>();
        t.identity_hits += identity_hit;
        t.check_cos += check["similarity"].get<double>();
        t.check_hits += check_hit;
        t.style_hits += style_hit;
        t.seconds += method_seconds[m];
      }
      strips.push_back(run.strip);
    }
    if (run.ok && run.with_portrait) {
      const json& seconds = run.record["seconds"];
      const double photo_style = run.record["photo_style_distance"];
      std::array<double, kPortraitCount> style_distance{};
      for (int m = 0; m < kPortraitCount; ++m) {
        const portrait::PortraitDescriptors& d = run.portraits[m];
        bool identity_hit = false, check_hit = false, style_hit = false;
        const json identity = score(d.identity, run.content, identities, content_pool, contents,
                                    scoring::cosine_similarity, identity_hit);
        const json check = score(run.portrait_checks[m], run.content, checks, check_pool, contents,
                                 scoring::cosine_similarity, check_hit);
        const json style = score(d.style, run.style, whole_styles, whole_style_pool, styles,
                                 scoring::style_similarity, style_hit);
        style_distance[m] = -style["similarity"].get<double>();
        json record = {{"identity", identity}, {"identity_check", check}, {"style", style}};
        PortraitTotals& t = portrait_totals[m];
        if (d.landmark_nme) {
          record["landmark_nme"] = *d.landmark_nme;
          ++t.nme_n;
          t.nme += *d.landmark_nme;
          t.nme_within += *d.landmark_nme <= kLandmarkNmeBar;
        } else {
          record["landmark_error"] = d.landmark_error;
        }
        ++t.n;
        t.identity_cos += identity["similarity"].get<double>();
        t.identity_hits += identity_hit;
        t.check_hits += check_hit;
        t.style_hits += style_hit;
        t.style_distance += style_distance[m];
        t.below_photo += style_distance[m] < photo_style;
        t.seconds += seconds["geometry"].get<double>() + seconds["texture_ours"].get<double>() +
                     seconds[m == kPortrait ? "portrait" : "portrait_2d"].get<double>();
        run.record["methods"][kPortraitMethods[m].key] = record;
      }
      PortraitTotals& ours = portrait_totals[kPortrait];
      ours.within_2d += style_distance[kPortrait] <= style_distance[kPortraitFlat];
      const json& bust = run.record["bust"];
      if (bust.contains("coverage_ratio")) {
        ++ours.busts;
        ours.bust_covers += bust["coverage_ratio"].get<double>() >= kBustCoverageBar;
        ours.seam_within +=
            bust["seam_colour_step"].get<double>() <= bust["nearby_colour_step"].get<double>();
      }
    }
    pair_records.push_back(run.record);
  }

  json summary = json::object();
  for (int m = 0; m < kMethodCount; ++m) {
    if (m == kFlat && !options.with_2d) continue;
    const Totals& t = totals[m];
    const double n = std::max(1, t.n);
    summary[kMethods[m].key] = {{"label", kMethods[m].label},
                                {"pairs", t.n},
                                {"identity_cos_mean", t.identity_cos / n},
                                {"identity_top1", t.identity_hits / n},
                                {"identity_check_cos_mean", t.check_cos / n},
                                {"identity_check_top1", t.check_hits / n},
                                {"style_top1", t.style_hits / n},
                                {"style_distance_mean", t.style_distance / n},
                                {"seconds", t.seconds}};
    if (m != kGeometryOnly && t.n > 0) {
      summary[kMethods[m].key]["identity_above_floor"] = t.above_floor;
      summary[kMethods[m].key]["identity_ratio_worst"] = t.worst_ratio;
      summary[kMethods[m].key]["identity_ratio_worst_pair"] = t.worst_pair;
      if (m == kOurs) summary[kMethods[m].key]["likeness_floor_blended"] = t.floor_blended;
    }
  }
  json portrait_summary = json::object();
  if (options.with_portrait) {
    for (int m = 0; m < kPortraitCount; ++m) {
      const PortraitTotals& t = portrait_totals[m];
      const double n = std::max(1, t.n);
      portrait_summary[kPortraitMethods[m].key] = {
          {"label", kPortraitMethods[m].label},
          {"pairs", t.n},
          {"identity_cos_mean", t.identity_cos / n},
          {"identity_top1", t.identity_hits / n},
          {"identity_check_top1", t.check_hits / n},
          {"style_top1", t.style_hits / n},
          {"style_distance_mean", t.style_distance / n},
          {"style_below_photo", t.below_photo},
          {"landmark_nme_mean", t.nme / std::max(1, t.nme_n)},
          {"landmark_nme_found", t.nme_n},
          {"landmark_nme_within_bar", t.nme_within},
          {"seconds", t.seconds}};
    }
    json& ours = portrait_summary[kPortraitMethods[kPortrait].key];
    ours["style_within_2d"] = portrait_totals[kPortrait].within_2d;
    ours["busts"] = portrait_totals[kPortrait].busts;
    ours["bust_coverage_within_bar"] = portrait_totals[kPortrait].bust_covers;
    ours["bust_seam_within_nearby"] = portrait_totals[kPortrait].seam_within;
  }
  if (!strips.empty()) writer.png("eval.png", stack(strips));
  const int failed = static_cast<int>(
      std::count_if(runs.begin(), runs.end(), [](const PairRun& r) { return !r.ok; }));
  json report = {
      {"parameters",
       {{"content_dir", options.content_dir.string()},
        {"style_dir", options.style_dir.string()},
        {"pairs_requested", options.named_pairs.empty() ? json(options.pairs) : json("named")},
        {"params", job_params_to_json(options.params)},
        {"texture", texture::texture_options_json(tex_options)},
        {"score_size", scoring::kScoreSize},
        {"choices", kChoices},
        {"landmark_nme_bar", kLandmarkNmeBar},
        {"bust_coverage_bar", kBustCoverageBar},
        {"identity_ratio_bar", kIdentityRatioBar}}},
      {"seed", options.params.seed},
      {"feature_net", texture::resolve_feature_net(options.feature_net)},
      {"descriptors", std::string(scoring::kDescriptorNote) + "; " + kEvaluationNote},
      {"assets", core::asset_sources()},
      {"contents", content_pool.members.size()},
      {"styles", style_pool.members.size()},
      {"pairs", pair_records},
      {"failed_pairs", failed},
      {"summary", summary},
      {"portrait_summary", portrait_summary},
      {"total_seconds", seconds_since(start)},
  };
  writer.json_file("eval.json", report);
  return report;
}

std::string summary_table(const json& report) {
  std::string table;
  char line[256];
  std::snprintf(line, sizeof line, "%-14s %6s %13s %15s %12s %12s %15s %10s\n", "method", "pairs",
                "identity cos", "identity top-1", "check top-1", "style top-1", "style distance",
                "seconds");
  table += line;
  for (const Method& m : kMethods) {
    if (!report.at("summary").contains(m.key)) continue;
    const json& s = report.at("summary").at(m.key);
    std::snprintf(line, sizeof line, "%-14s %6d %13.3f %15.3f %12.3f %12.3f %15.3f %10.1f\n",
                  m.label, s.at("pairs").get<int>(), s.at("identity_cos_mean").get<double>(),
                  s.at("identity_top1").get<double>(), s.at("identity_check_top1").get<double>(),
                  s.at("style_top1").get<double>(), s.at("style_distance_mean").get<double>(),
                  s.at("seconds").get<double>());
    table += line;
  }
  for (const Method& m : kMethods) {
    const json& s = report.at("summary").value(m.key, json::object());
    if (!s.contains("identity_above_floor")) continue;
    std::snprintf(line, sizeof line,
                  "%s: identity >= %.2fx the geometry-only result's on %d of %d pairs; worst %.3fx "
                  "(%s)\n",
                  m.label, report.at("parameters").at("identity_ratio_bar").get<double>(),
                  s.at("identity_above_floor").get<int>(), s.at("pairs").get<int>(),
                  s.at("identity_ratio_worst").get<double>(),
                  s.at("identity_ratio_worst_pair").get<std::string>().c_str());
    table += line;
    if (s.contains("likeness_floor_blended")) {
      std::snprintf(line, sizeof line,
                    "%s: the likeness floor (%.2f) blended the photo back into %d\n", m.label,
                    report.at("parameters").at("params").at("likeness_floor").get<double>(),
                    s.at("likeness_floor_blended").get<int>());
      table += line;
    }
  }
  if (!report.value("portrait_summary", json::object()).empty()) {
    std::snprintf(line, sizeof line, "%-14s %6s %13s %15s %12s %12s %15s %12s %10s\n",
                  "whole picture", "pairs", "identity cos", "identity top-1", "check top-1",
                  "style top-1", "style distance", "NME (<=5%)", "seconds");
    table += line;
    for (const Method& m : kPortraitMethods) {
      const json& s = report.at("portrait_summary").at(m.key);
      char nme[32];
      std::snprintf(nme, sizeof nme, "%.3f (%d/%d)", s.at("landmark_nme_mean").get<double>(),
                    s.at("landmark_nme_within_bar").get<int>(), s.at("pairs").get<int>());
      std::snprintf(line, sizeof line, "%-14s %6d %13.3f %15.3f %12.3f %12.3f %15.3f %12s %10.1f\n",
                    m.label, s.at("pairs").get<int>(), s.at("identity_cos_mean").get<double>(),
                    s.at("identity_top1").get<double>(), s.at("identity_check_top1").get<double>(),
                    s.at("style_top1").get<double>(), s.at("style_distance_mean").get<double>(),
                    nme, s.at("seconds").get<double>());
      table += line;
    }
    const json& ours = report.at("portrait_summary").at(kPortraitMethods[kPortrait].key);
    std::snprintf(line, sizeof line,
                  "portrait: style below the photo's on %d of %d pairs, no worse than portrait 2D "
                  "on %d; busts %d, covering >= 1.5x the face on %d, seam step <= nearby on %d\n",
                  ours.at("style_below_photo").get<int>(), ours.at("pairs").get<int>(),
                  ours.at("style_within_2d").get<int>(), ours.at("busts").get<int>(),
                  ours.at("bust_coverage_within_bar").get<int>(),
                  ours.at("bust_seam_within_nearby").get<int>());
    table += line;
  }
  std::snprintf(line, sizeof line,
                "%d contents, %d styles, %d failed pairs, top-1 among up to %d, %.1f s in all\n",
                report.at("contents").get<int>(), report.at("styles").get<int>(),
                report.at("failed_pairs").get<int>(),
                report.at("parameters").at("choices").get<int>(),
                report.at("total_seconds").get<double>());
  table += line;
  return table;
}

}  // namespace p3d::evaluation
