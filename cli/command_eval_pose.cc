// `portrait3d eval-pose`: the result's frontal render on turned photos and artworks, and mirror
// consistency (pipeline/evaluation/pose_evaluation.h).

#include <cstdio>
#include <filesystem>
#include <iostream>

#include "cli/args.h"
#include "cli/command.h"
#include "pipeline/core/assets.h"
#include "pipeline/evaluation/pose_evaluation.h"
#include "proto/error.h"

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;

int run_eval_pose(Args& args) {
  args.parse({"data", "out", "turned-deg", "view-size", "measure"}, {"write-inputs"});
  if (args.help()) {
    std::cout << "  --data DIR        research data (default ../shared/data)\n"
                 "  --out DIR         eval_pose.json, eval_pose.png (default eval-pose)\n"
                 "  --turned-deg D    |yaw| from which an image counts as turned (default 12)\n"
                 "  --view-size PX    side of the frontal render (default 256)\n"
                 "  --write-inputs    also write each case's inputs to DIR/cases/NAME/\n"
                 "  --measure FILE    only measure this frontal render (repeat; e.g. another\n"
                 "                    build's views/0.png of the written inputs)\n";
    return 0;
  }
  args.expect_positionals(0, 0, "flags only (see --help)");
  if (args.has("measure")) {
    std::vector<fs::path> files;
    for (const std::string& f : args.values("measure")) files.emplace_back(f);
    std::cout << evaluation::measure_renders(files).dump(1) << "\n";
    return 0;
  }
  evaluation::PoseEvalOptions options;
  options.data_dir = args.has("data") ? fs::path(*args.value("data")) : core::research_data_dir();
  options.out_dir = args.value_or("out", "eval-pose");
  options.turned_deg = args.double_or("turned-deg", 12, 0, 60);
  options.view_size = args.int_or("view-size", 256, 64, 1024);
  options.write_inputs = args.has("write-inputs");
  const nlohmann::json report = evaluation::run_pose_evaluation(
      options, [](const std::string& line) { std::fprintf(stderr, "%s\n", line.c_str()); });
  std::cout << evaluation::pose_summary_table(report);
  return 0;
}

P3D_COMMAND("eval-pose",
            "eval-pose [--data DIR] [--out DIR] [--turned-deg D] [--view-size PX] "
            "[--write-inputs] [--measure FILE ...]",
            "is the result frontal on turned photos and artworks; mirror consistency",
            run_eval_pose);

}  // namespace
}  // namespace p3d::cli
