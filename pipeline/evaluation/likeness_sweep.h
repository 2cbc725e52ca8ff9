#pragma once
// The style/likeness trade-off (`portrait3d eval --likeness-sweep W,...`): the evaluation run
// once per value of the likeness control (JobParams::content_weight, which also scales the
// texture loss's identity term), and a plot of identity and style against it, so a user can
// see what the slider does. Torch-free interface.

#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "pipeline/evaluation/evaluation.h"

namespace p3d::evaluation {

// Runs run_evaluation with options.params.content_weight set to each of `weights` (each in the
// job parameter's range, at least two, ascending) into out_dir/content_weight_<W>/, then
// writes out_dir/tradeoff.json (returned: per weight the "ours" summary) and
// out_dir/tradeoff.png (tradeoff_plot). Throws p3d::Error(kInvalidArgument) for bad weights.
nlohmann::json run_likeness_sweep(const EvalOptions& options, const std::vector<double>& weights,
                                  const EvalLogFn& log = {});

// The plot of a tradeoff.json: identity top-1 (faceres and the second recogniser) and style
// top-1 (thick), identity cosine and style distance means (thin) against the likeness control on
// a log axis.
cv::Mat tradeoff_plot(const nlohmann::json& tradeoff);

}  // namespace p3d::evaluation
