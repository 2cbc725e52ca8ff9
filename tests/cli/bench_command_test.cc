// `portrait3d bench` end to end: it runs real `stylize` jobs as child processes (tiny sizes
// here) and reports their stage times and peak memory; the jobs' artifacts are checked too.

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "tests/support/run_process.h"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using p3d::testing::run_portrait3d;

const fs::path kPhotos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";

TEST(BenchCommand, RunsJobsAndReportsTheirStagesAndMemory) {
  const fs::path content = kPhotos / "grace_hopper.jpg", style = kPhotos / "astronaut.png";
  if (!fs::exists(content) || !fs::exists(style)) GTEST_SKIP() << "run deploy/test.sh first";
  const fs::path out = fs::temp_directory_path() / "p3d_bench_command_test";
  fs::remove_all(out);
  const auto run = run_portrait3d("bench --presets fast --iterations 2 --pair " + content.string() +
                                  ":" + style.string() + " --out " + out.string());
  ASSERT_EQ(run.status, 0) << run.output;
  EXPECT_NE(run.output.find("grace_hopper__astronaut"), std::string::npos) << run.output;

  std::ifstream in(out / "bench.json");
  ASSERT_TRUE(in.good());
  const json report = json::parse(in);
  ASSERT_EQ(report.at("runs").size(), 1u);
  const json& r = report["runs"][0];
  EXPECT_EQ(r.at("exit_status"), 0);
  EXPECT_EQ(r.at("preset"), "fast");
  EXPECT_EQ(r.at("texture").at("iterations"), 2);
  // A job holds at least the models (> 100 MiB) and far less than the 2 GB budget here.
  EXPECT_GT(r.at("peak_rss_mib").get<double>(), 100.0);
  EXPECT_LT(r.at("peak_rss_mib").get<double>(), 2048.0);
  const double geometry = r.at("stage_seconds").at("geometry"),
               texture = r.at("stage_seconds").at("texture");
  EXPECT_GT(geometry, 0.0);
  EXPECT_GT(texture, 0.0);
  EXPECT_GE(r.at("wall_seconds").get<double>(), geometry + texture);
  const json& parts = r.at("texture").at("seconds").at("optimize_parts");
  for (const char* part : {"render", "features", "loss", "backward", "step"}) {
    EXPECT_GT(parts.at(part).get<double>(), 0.0) << part;
  }
  const fs::path job = out / "fast" / "grace_hopper__astronaut" / "job";
  for (const char* artifact : {"model.glb", "texture.png", "views.png", "result.json"}) {
    EXPECT_GT(fs::file_size(job / artifact), 0u) << artifact;
  }
  // The job scores itself as `portrait3d eval` does: the photo-textured mesh is still Grace
  // Hopper to faceres, and no render has the artwork's exact style.
  const json result = json::parse(std::ifstream(job / "result.json"));
  const json& scores = result.at("scores");
  EXPECT_FALSE(scores.contains("error")) << scores.dump();
  // The likeness floor holds by the scores the job reports, and it reports what they say.
  const json& floor = result.at("texture").at("likeness_floor");
  EXPECT_EQ(floor.at("floor"), 0.9);
  const double photo_identity = scores.at("photo_texture").at("identity_cosine");
  const double result_identity = scores.at("result").at("identity_cosine");
  EXPECT_NEAR(floor.at("photo_identity_cosine").get<double>(), photo_identity, 1e-9);
  EXPECT_NEAR(floor.at("identity_cosine_after").get<double>(), result_identity, 1e-9);
  EXPECT_GE(result_identity, 0.9 * photo_identity);
  EXPECT_EQ(r.at("scores"), scores);
  for (const char* key : {"result", "photo_texture"}) {
    const double identity = scores.at(key).at("identity_cosine");
    EXPECT_GT(identity, 0.5) << key;
    EXPECT_LE(identity, 1.0) << key;
    EXPECT_GT(scores.at(key).at("style_distance").get<double>(), 0.0) << key;
  }
  EXPECT_GT(r.at("stage_seconds").at("scoring").get<double>(), 0.0);
  // The texture is scored as it is optimised: the photo's texture first, the result last.
  const json& curve = scores.at("curve");
  ASSERT_EQ(curve.size(), 2u) << curve.dump();
  EXPECT_EQ(curve[0].at("iteration"), 0);
  EXPECT_EQ(curve[1].at("iteration"), 2);
  EXPECT_NEAR(curve[1].at("style_distance").get<double>(),
              scores.at("result").at("style_distance").get<double>(), 1e-9);
  EXPECT_NEAR(curve[0].at("identity_cosine").get<double>(),
              scores.at("photo_texture").at("identity_cosine").get<double>(), 0.05);
  fs::remove_all(out);
}

// Processes whose arguments include `word` and `path` (read from /proc).
std::vector<int> processes_with(const std::string& word, const std::string& path) {
  std::vector<int> found;
  for (const fs::directory_entry& e : fs::directory_iterator("/proc")) {
    const std::string name = e.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    std::ifstream in(e.path() / "cmdline");
    std::vector<std::string> args;
    for (std::string arg; std::getline(in, arg, '\0');) args.push_back(arg);
    const auto has = [&](const std::string& a) {
      return std::find(args.begin(), args.end(), a) != args.end();
    };
    if (has(word) && has(path)) found.push_back(std::stoi(name));
  }
  return found;
}

TEST(BenchCommand, StoppingTheBenchStopsItsJob) {
  const fs::path content = kPhotos / "grace_hopper.jpg", style = kPhotos / "astronaut.png";
  if (!fs::exists(content) || !fs::exists(style)) GTEST_SKIP() << "run deploy/test.sh first";
  const fs::path out = fs::temp_directory_path() / "p3d_bench_stop_test";
  fs::remove_all(out);
  const fs::path dir = out / "fast" / "grace_hopper__astronaut";
  const std::string binary = std::string(P3D_BINARY_DIR) + "/portrait3d";
  const std::vector<std::string> argv = {
      binary,         "bench",     "--presets", "fast",
      "--iterations", "500",       "--pair",    content.string() + ":" + style.string(),
      "--out",        out.string()};
  std::vector<char*> raw;
  for (const std::string& a : argv) raw.push_back(const_cast<char*>(a.c_str()));
  raw.push_back(nullptr);
  pid_t bench = 0;
  ASSERT_EQ(posix_spawn(&bench, binary.c_str(), nullptr, nullptr, raw.data(), environ), 0);
  // Once the job has reported progress it is surely running.
  for (int i = 0; i < 600 && !(fs::exists(dir / "log.txt") && fs::file_size(dir / "log.txt") > 0);
       ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_FALSE(processes_with("stylize", (dir / "job").string()).empty());
  kill(bench, SIGTERM);
  int status = 0;
  ASSERT_EQ(waitpid(bench, &status, 0), bench);
  EXPECT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGTERM);
  // The job got SIGTERM too: gone within a few seconds, not after its 500 iterations.
  for (int i = 0; i < 50 && !processes_with("stylize", (dir / "job").string()).empty(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  EXPECT_TRUE(processes_with("stylize", (dir / "job").string()).empty());
  fs::remove_all(out);
}

TEST(BenchCommand, BadPairsAndPresetsAreOneLineErrors) {
  auto run = run_portrait3d("bench --pair no-colon-here");
  EXPECT_NE(run.status, 0);
  EXPECT_NE(run.output.find("CONTENT:STYLE"), std::string::npos) << run.output;
  run = run_portrait3d("bench --presets quick --pair /nonexistent-a.jpg:/nonexistent-b.jpg");
  EXPECT_NE(run.status, 0);
  EXPECT_NE(run.output.find("is not a file"), std::string::npos) << run.output;
}

}  // namespace
