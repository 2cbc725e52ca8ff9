#pragma once
// The whole pipeline as one job: content photo + style artwork in, artifacts on disk out.
// run_job is the p3d::JobFn that the server's workers run; `portrait3d stylize` calls
// run_stylize with the same inputs plus developer-only choices.

#include <atomic>
#include <string>

#include "proto/job.h"

namespace p3d::pipeline {

// Choices that are not part of the public job parameters (benchmarks and evaluation).
struct StylizeExtras {
  std::string feature_net;  // "" = the default network (see texture_stage.h)
  std::string precision;    // "" = the default (TextureStageOptions::precision)
  bool write_views = true;  // rendered views and the contact sheet
  // Iterations between scores of the texture as it is optimised (result.json scores.curve,
  // also at iteration 0 and after the last); 0 = none.
  int score_every = 10;
  // Iterations between frontal previews of the texture (preview.png, also at iteration 0 and
  // after the last) for a client to watch; 0 = none.
  int preview_every = 10;
  int detail_levels = -1;        // TextureStageOptions::detail_levels (-1 = auto)
  double identity_weight = 1.0;  // TextureStageOptions::identity_weight (0 = the term off)
};

// Runs every stage and writes into input.output_dir: model.glb, texture.png,
// texture_content.png, views/N.png, views.png, landmarks.json, result.json, and while it runs
// the pictures of JobProgress::pictures (landmarks_content.png, landmarks_style.png once the
// geometry is done, then preview.png every extras.preview_every texture iterations). Each file is
// written under a temporary name and renamed, so no reader sees half a file.
// Throws p3d::Error: kInvalidImage / kNoFace / ... for bad input, kCanceled once `cancel` is set.
JobOutcome run_stylize(const JobInput& input, const StylizeExtras& extras,
                       const ProgressFn& progress, const std::atomic<bool>& cancel);

// An animation job: input.rig and input.texture (a finished stylization's rig.json and
// texture.png) animated by input.driving_video, without the texture stage: model.glb with the
// motion, reenactment.webm and animation.json in input.output_dir. Throws p3d::Error
// (kInvalidVideo, kVideoTooLarge, kNoFace, kInvalidArgument for a bad rig, kCanceled).
JobOutcome run_animation(const JobInput& input, const ProgressFn& progress,
                         const std::atomic<bool>& cancel);

// The p3d::JobFn of the service: run_animation for an animation job, else run_stylize with the
// defaults.
JobOutcome run_job(const JobInput& input, const ProgressFn& progress,
                   const std::atomic<bool>& cancel);

// Loads and verifies every model so the first job does not pay for it (server readiness).
void warm_up();

}  // namespace p3d::pipeline
