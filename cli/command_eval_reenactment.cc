// `portrait3d eval-reenactment`: how closely a reenactment clip's stylized head follows its
// driving frames (pipeline/evaluation/reenactment_evaluation.h).

#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/evaluation/reenactment_evaluation.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

int run_eval_reenactment(Args& args) {
  args.parse({"ceiling"}, {});
  if (args.help()) {
    std::cout << "  CLIP...         reenactment.webm files to measure\n"
                 "  --ceiling V     also the measure's ceiling: video V beside its mirror image\n";
    return 0;
  }
  args.expect_positionals(args.has("ceiling") ? 0 : 1, 1000, "reenactment clips");
  nlohmann::json report = {{"clips", nlohmann::json::array()}};
  for (const std::string& clip : args.positionals()) {
    report["clips"].push_back(evaluation::evaluate_reenactment_clip(clip));
  }
  if (auto video = args.value("ceiling")) {
    report["ceiling"] = evaluation::evaluate_mirror_ceiling(*video);
  }
  std::cout << report.dump(1) << "\n";
  return 0;
}

P3D_COMMAND("eval-reenactment", "eval-reenactment CLIP... [--ceiling VIDEO]",
            "mouth and eye opening correlation and yaw error of reenactment clips",
            run_eval_reenactment);

}  // namespace
}  // namespace p3d::cli
