// `portrait3d bench`: per-stage times and peak memory of whole `stylize` jobs, per preset, on
// dev pairs. Each job runs as a child process of this executable so its peak resident memory
// (wait4's ru_maxrss) is the job's alone and one job's caches do not speed up the next.

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>

#include <nlohmann/json.hpp>

#include "cli/args.h"
#include "cli/command.h"
#include "cli/job_flags.h"
#include "pipeline/core/assets.h"
#include "pipeline/core/timing.h"
#include "pipeline/texture/texture_stage.h"
#include "proto/error.h"

extern char** environ;

namespace p3d::cli {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct ChildRun {
  int status = -1;  // exit status, -1 when killed by a signal
  double wall_seconds = 0;
  double peak_rss_mib = 0;
};

// The job running now, so that a bench stopped by SIGINT or SIGTERM does not leave it behind.
volatile sig_atomic_t running_child = 0;

void stop_child_and_exit(int signal_number) {
  if (running_child > 0) kill(running_child, SIGTERM);
  std::signal(signal_number, SIG_DFL);
  std::raise(signal_number);
}

// Runs argv with stdout and stderr written to `log`.
ChildRun run_child(const std::vector<std::string>& argv, const fs::path& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::vector<char*> raw;
  for (const std::string& a : argv) raw.push_back(const_cast<char*>(a.c_str()));
  raw.push_back(nullptr);
  const auto start = std::chrono::steady_clock::now();
  pid_t pid = 0;
  const int spawned = posix_spawn(&pid, raw[0], &actions, nullptr, raw.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (spawned != 0) throw Error(ErrorCode::kInternal, "bench: cannot start " + argv[0]);
  running_child = pid;
  int status = 0;
  rusage usage{};
  while (wait4(pid, &status, 0, &usage) < 0 && errno == EINTR) {
  }
  running_child = 0;
  ChildRun run;
  run.wall_seconds = core::seconds_since(start);
  run.peak_rss_mib = static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB
  run.status = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return run;
}

double number_at(const json& j, const json::json_pointer& p) {
  return j.contains(p) && j.at(p).is_number() ? j.at(p).get<double>() : 0.0;
}

// Dev pairs of the research data (images/content x images/style) that the bench runs by
// default: a painting, a caricature and a cartoon, each with a photo.
const char* const kDefaultPairs[][2] = {
    {"obama_official_portrait.jpg", "picasso_self_portrait_1907.jpg"},
    {"grace_hopper.jpg", "caricature_liv_tyler.jpg"},
    {"ffhq_000001.jpg", "cartoon_disney_rapunzel.jpg"},
};

struct Pair {
  fs::path content, style;
  std::string name;  // "<content stem>__<style stem>"
};

Pair pair_of(const fs::path& content, const fs::path& style) {
  for (const fs::path& p : {content, style}) {
    if (!fs::is_regular_file(p)) {
      throw Error(ErrorCode::kInvalidArgument, "bench: " + p.string() + " is not a file");
    }
  }
  return {content, style, content.stem().string() + "__" + style.stem().string()};
}

// The --pair flags, or the default dev pairs.
std::vector<Pair> bench_pairs(const Args& args) {
  std::vector<Pair> pairs;
  for (const auto& [content, style] : pair_flags(args)) pairs.push_back(pair_of(content, style));
  if (!pairs.empty()) return pairs;
  const fs::path images = core::research_data_dir() / "images";
  for (const auto& p : kDefaultPairs) {
    pairs.push_back(pair_of(images / "content" / p[0], images / "style" / p[1]));
  }
  return pairs;
}

int run_bench(Args& args) {
  args.parse(
      {"pair", "presets", "feature-net", "precision", "iterations", "out", "threads", "seed"}, {});
  if (args.help()) {
    std::cout
        << "  --pair C:S          a content:style pair of image paths; repeat for more\n"
           "                      (default: three dev pairs of the research data)\n"
           "  --presets LIST      comma-separated presets (default fast,default)\n"
           "  --feature-net NAME  texture feature network (default: the product's)\n"
           "  --precision P       the texture loss's products: auto, float32, bfloat16\n"
           "  --iterations N      override the presets' iteration counts\n"
           "  --threads N         torch threads of each job (default: the machine's)\n"
           "  --seed N            job seed (default 0)\n"
           "  --out DIR           job outputs, their logs and bench.json (default bench-out)\n";
    return 0;
  }
  args.expect_positionals(0, 0, "flags only (see --help)");
  const std::vector<Pair> pairs = bench_pairs(args);
  const std::vector<std::string> presets = args.list_or("presets", "fast,default");
  for (const std::string& preset : presets) texture::texture_preset(preset);  // rejects a bad name
  const fs::path out = args.value_or("out", "bench-out");
  const fs::path self = fs::read_symlink("/proc/self/exe");

  std::signal(SIGINT, stop_child_and_exit);
  std::signal(SIGTERM, stop_child_and_exit);
  json runs = json::array();
  // pict_%: the pictures a client watches a job by (stage_seconds.pictures) as a share of the
  // whole job's wall time (issue 12 keeps it under 3 %).
  // portr_s and bust_s: the whole portrait (portrait.png) and its bust (portrait.glb).
  std::printf("%-8s %-46s %5s %5s %8s %8s %8s %8s %8s %8s %8s %6s %8s %8s %9s %7s %7s\n", "preset",
              "pair", "iters", "view", "geom_s", "tex_s", "portr_s", "bust_s", "export_s",
              "score_s", "pict_s", "pict_%", "total_s", "s/iter", "peak_MiB", "id_cos", "style_d");
  for (const std::string& preset : presets) {
    for (const Pair& pair : pairs) {
      const fs::path dir = out / preset / pair.name;
      fs::remove_all(dir);
      fs::create_directories(dir);
      std::vector<std::string> argv = {self.string()};
      if (const auto t = args.value("threads")) argv.insert(argv.end(), {"--threads", *t});
      argv.insert(argv.end(), {"stylize", "--content", pair.content.string(), "--style",
                               pair.style.string(), "--out", (dir / "job").string(), "--preset",
                               preset, "--seed", args.value_or("seed", "0")});
      if (const auto f = args.value("feature-net")) argv.insert(argv.end(), {"--feature-net", *f});
      if (const auto p = args.value("precision")) argv.insert(argv.end(), {"--precision", *p});
      if (const auto n = args.value("iterations")) argv.insert(argv.end(), {"--iterations", *n});
      std::fprintf(stderr, "[bench] %s %s ...\n", preset.c_str(), pair.name.c_str());
      const ChildRun child = run_child(argv, dir / "log.txt");
      json run = {{"preset", preset},
                  {"pair", pair.name},
                  {"exit_status", child.status},
                  {"wall_seconds", child.wall_seconds},
                  {"peak_rss_mib", child.peak_rss_mib},
                  {"log", (dir / "log.txt").string()}};
      std::ifstream result_file(dir / "job" / "result.json");
      if (child.status != 0 || !result_file) {
        std::printf("%-8s %-46s failed (exit %d), see %s\n", preset.c_str(), pair.name.c_str(),
                    child.status, (dir / "log.txt").c_str());
        runs.push_back(run);
        continue;
      }
      const json result = json::parse(result_file);
      const json::json_pointer tex("/texture");
      const double iterations = number_at(result, tex / "iterations");
      run["stage_seconds"] = result.at("stage_seconds");
      run["texture"] = result.at("texture");
      run["seconds_per_iteration"] =
          iterations > 0 ? number_at(result, tex / "seconds" / "optimize") / iterations : 0.0;
      run["scores"] = result.at("scores");
      // A job whose scoring failed has no scores; the table shows NaN then.
      const auto score = [&](const char* name) {
        const json& r = result.at("scores").value("result", json::object());
        return r.contains(name) ? r.at(name).get<double>() : std::nan("");
      };
      const double pictures = number_at(result, json::json_pointer("/stage_seconds/pictures"));
      std::printf(
          "%-8s %-46s %5.0f %5.0f %8.1f %8.1f %8.1f %8.1f %8.1f %8.1f %8.2f %6.2f %8.1f %8.3f "
          "%9.0f "
          "%7.3f %7.3f\n",
          preset.c_str(), pair.name.c_str(), iterations, number_at(result, tex / "view_size"),
          number_at(result, json::json_pointer("/stage_seconds/geometry")),
          number_at(result, json::json_pointer("/stage_seconds/texture")),
          number_at(result, json::json_pointer("/stage_seconds/portrait")),
          number_at(result, json::json_pointer("/stage_seconds/bust")),
          number_at(result, json::json_pointer("/stage_seconds/export")),
          number_at(result, json::json_pointer("/stage_seconds/scoring")), pictures,
          100 * pictures / child.wall_seconds, child.wall_seconds,
          run["seconds_per_iteration"].get<double>(), child.peak_rss_mib, score("identity_cosine"),
          score("style_distance"));
      std::fflush(stdout);
      runs.push_back(run);
    }
  }
  fs::create_directories(out);
  std::ofstream(out / "bench.json") << json{{"runs", runs}}.dump(2) << "\n";
  return 0;
}

P3D_COMMAND("bench",
            "bench [--pair CONTENT:STYLE ...] [--presets fast,default,high] [--feature-net NAME] "
            "[--precision P] "
            "[--iterations N] [--threads N] [--seed N] [--out DIR]",
            "per-stage times and peak memory of whole stylize jobs, per preset", run_bench);

}  // namespace
}  // namespace p3d::cli
