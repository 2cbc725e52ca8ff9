#pragma once
// The job contract between the server and the pipeline: what a job asks for, how it reports
// progress, and what it produces. The server never sees tensors; the pipeline never sees HTTP.

#include <array>
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace p3d {

using Landmarks68 = std::vector<std::array<double, 2>>;  // 68 [x, y] points, image pixels

struct FaceBox {
  double x = 0, y = 0, width = 0, height = 0;  // image pixels
};

// User-facing controls of one stylization. Ranges are checked by parse_job_params.
struct JobParams {
  std::string preset = "default";  // "fast", "default", "high"
  uint64_t seed = 0;
  double style_weight = 1.0;    // kWeightRange
  double content_weight = 1.0;  // kWeightRange
  double geometry_scale = 1.0;  // k in l_z = l_x + k (translated - l_x), kGeometryScaleRange
  int iterations = 0;           // 0 = the preset's; else [1, 5000]
  int view_size = 0;            // 0 = the preset's; else [64, 1024]
  int texture_size = 0;         // 0 = the preset's; else [128, 4096], a power of two
  // The least share of the photo texture's identity the stylized face keeps (faceres cosine,
  // as scored); below it the photo's features are blended back in (pipeline/likeness_floor.h).
  // [0, 1]; 0 = off.
  double likeness_floor = 0.9;
  std::optional<Landmarks68> content_landmarks;
  std::optional<Landmarks68> style_landmarks;
  std::optional<FaceBox> content_box;
  std::optional<FaceBox> style_box;
  // The whole portrait (portrait.png): made by default; its guide's weight (kWeightRange) pulls
  // the picture's face towards the stylized head rendered into it. 0.25, not 1: at 1 the guide
  // held the whole picture back from the style (README, "The whole portrait").
  bool portrait = true;
  double portrait_guide_weight = 0.25;
  // The bust (portrait.glb, portrait_views.png): the portrait's person as one mesh; needs the
  // portrait.
  bool bust = true;
  // Where the service POSTs the job resource as it changes ("" = nowhere), and on which events
  // (kWebhookEvents; Replicate's names). Checked by parse_job_params as a URL only; whether
  // its host may be called is the server's decision.
  std::string webhook;
  std::vector<std::string> webhook_events_filter = {"output", "completed"};
};

// The events a webhook may ask for, in the order a job goes through them: it starts running,
// it shows a new live picture (JobProgress::pictures), it ends (succeeded, failed or canceled).
constexpr const char* kWebhookEvents[] = {"start", "output", "completed"};

struct ParamRange {
  double min, max;
};
constexpr ParamRange kWeightRange{0, 10};
constexpr ParamRange kGeometryScaleRange{0, 2};
constexpr ParamRange kLikenessFloorRange{0, 1};

// The user-facing controls as a client builds a form from them: each with its default and its
// range or choices (GET /v1/limits).
nlohmann::json job_params_form();

// Parses and range-checks the JSON "params" of a job. Unknown fields are rejected. Throws
// p3d::Error(kInvalidArgument) whose message starts with the offending field's name.
JobParams parse_job_params(const nlohmann::json& json);
nlohmann::json job_params_to_json(const JobParams& params);

// Progress of a running job, reported by the pipeline as it goes.
// A picture a running job shows, and which write of the job's pictures last replaced it.
struct LivePicture {
  std::string name;
  int version = 0;  // JobProgress::pictures_written just after its last write
};

struct JobProgress {
  std::string stage;      // "geometry", "texture", "export"
  int step = 0;           // iteration within the stage
  int steps = 0;          // total iterations of the stage (0 = unknown)
  double fraction = 0.0;  // whole job, 0..1
  // Pictures written so far into the job's output folder for a client to watch the job by
  // (is_live_picture_name in job_resource.h): the landmark overlays once geometry is done, then
  // preview.png, replaced by rename every few texture iterations. `pictures_written` counts
  // every write; each picture's version says which write last replaced it, so a client
  // fetches just the pictures that changed.
  std::vector<LivePicture> pictures;
  int pictures_written = 0;
};
using ProgressFn = std::function<void(const JobProgress&)>;

// Every field of a report, as a job store keeps it for the processes that show it.
nlohmann::json job_progress_to_json(const JobProgress& progress);
JobProgress job_progress_from_json(const nlohmann::json& json);

// What a driving video (reenactment) may be: the server's upload limits, and the limits the
// pipeline decodes under.
struct VideoLimits {
  int64_t max_bytes = 64 << 20;      // file size
  double max_seconds = 30;           // duration
  int max_frames = 900;              // frames
  int64_t max_pixels = 1920 * 1088;  // width * height of a frame
};

// A job stylizes a photo after an artwork, or (an animation job, `rig` set) animates a finished
// stylization again by another driving video, from its rig.json and texture.png.
struct JobInput {
  std::filesystem::path content_image;
  std::filesystem::path style_image;
  JobParams params;
  std::filesystem::path output_dir;     // exists and is empty; artifacts go here
  std::filesystem::path driving_video;  // optional (empty = none): animate the result by it
  VideoLimits driving_limits;
  std::filesystem::path rig, texture;  // an animation job's finished result
};

struct JobOutcome {
  std::vector<std::string> artifacts;  // paths relative to output_dir, e.g. "views/0.png"
  nlohmann::json stage_seconds = nlohmann::json::object();  // {"geometry": 1.2, ...}
};

// Runs one job. Throws p3d::Error on bad input (kCanceled when `cancel` became true).
using JobFn = std::function<JobOutcome(const JobInput& input, const ProgressFn& progress,
                                       const std::atomic<bool>& cancel)>;

}  // namespace p3d
