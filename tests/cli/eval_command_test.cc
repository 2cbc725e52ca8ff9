// `portrait3d eval` end to end through the real binary, on the Debian test photos at tiny
// sizes: the report's structure and ranges, failed pairs recorded, pictures, determinism.

#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/run_process.h"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using p3d::testing::ProcessResult;

const fs::path kPhotos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";
const std::string kEnv = "PORTRAIT3D_ASSETS_DIR=" P3D_SOURCE_DIR
                         "/assets PORTRAIT3D_MODELS_DIR=" P3D_SOURCE_DIR "/models";
const std::string kTiny = " --iterations 2 --view-size 64 --texture-size 128 --seed 7";

bool have_photos() {
  for (const char* name : {"grace_hopper.jpg", "astronaut.png", "messi5.jpg"}) {
    if (!fs::exists(kPhotos / name)) return false;
  }
  return true;
}

json read_json(const fs::path& path) {
  std::ifstream in(path);
  return json::parse(in);
}

class EvalCommand : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = fs::temp_directory_path() / ("p3d_eval_test_" + std::to_string(::getpid()));
    fs::remove_all(root_);
    fs::create_directories(root_ / "content");
    fs::create_directories(root_ / "style");
  }
  void TearDown() override { fs::remove_all(root_); }
  std::string dirs() const {
    return " --content-dir " + (root_ / "content").string() + " --style-dir " +
           (root_ / "style").string();
  }
  fs::path root_;
};

TEST_F(EvalCommand, BadFlagsAreOneLineErrors) {
  ProcessResult r = p3d::testing::run_portrait3d("eval --out x");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.output, "portrait3d: error [invalid_argument]: --content-dir is required\n");
  // The flags are checked before any image is decoded.
  const cv::Mat gray(64, 64, CV_8UC3, cv::Scalar::all(128));
  for (const char* file : {"content/a.png", "content/b.png", "style/s.png"}) {
    cv::imwrite((root_ / file).string(), gray);
  }
  const std::string out = " --out " + (root_ / "out").string();
  r = p3d::testing::run_portrait3d("eval" + dirs() + out + " --pairs 1", kEnv);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("[invalid_argument]: --pairs: must be in [2, 2]"), std::string::npos)
      << r.output;
  r = p3d::testing::run_portrait3d("eval" + dirs() + out + " --pair a:nobody", kEnv);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("no style image 'nobody'"), std::string::npos) << r.output;
  r = p3d::testing::run_portrait3d("eval" + dirs() + out + " --pair a", kEnv);
  EXPECT_NE(r.output.find("--pair must be CONTENT:STYLE"), std::string::npos) << r.output;
  r = p3d::testing::run_portrait3d("eval" + dirs() + out + " --preset slow", kEnv);
  EXPECT_NE(r.output.find("preset"), std::string::npos) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
}

TEST_F(EvalCommand, ScoresEveryPairRecordsFailuresAndDrawsStrips) {
  if (!have_photos()) GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  fs::copy_file(kPhotos / "grace_hopper.jpg", root_ / "content" / "grace_hopper.jpg");
  fs::copy_file(kPhotos / "astronaut.png", root_ / "content" / "astronaut.png");
  fs::copy_file(kPhotos / "messi5.jpg", root_ / "style" / "messi5.jpg");
  // An "artwork" without a face: its pairs fail and are recorded, the run goes on.
  cv::imwrite((root_ / "style" / "blank.png").string(),
              cv::Mat(200, 200, CV_8UC3, cv::Scalar::all(128)));
  const fs::path out = root_ / "out";
  const ProcessResult r = p3d::testing::run_portrait3d(
      "eval" + dirs() + " --out " + out.string() + " --preset fast" + kTiny, kEnv);
  ASSERT_EQ(r.status, 0) << r.output;
  for (const char* label : {"geometry only", "2D STROTSS", "ours", "identity top-1"}) {
    EXPECT_NE(r.output.find(label), std::string::npos) << label << "\n" << r.output;
  }
  EXPECT_NE(r.output.find("[eval 1/4] astronaut__blank: failed [no_face]"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("texture (2D STROTSS)"), std::string::npos) << r.output;

  const json report = read_json(out / "eval.json");
  EXPECT_EQ(report["seed"], 7);
  EXPECT_EQ(report["parameters"]["texture"]["iterations"], 2);
  EXPECT_FALSE(report["feature_net"].get<std::string>().empty());
  ASSERT_EQ(report["pairs"].size(), 4u);
  EXPECT_EQ(report["failed_pairs"], 2);
  EXPECT_EQ(report["contents"], 2);
  EXPECT_EQ(report["styles"], 1);
  int failed = 0;
  for (const json& pair : report["pairs"]) {
    SCOPED_TRACE(pair.dump());
    if (pair["style"] == "blank.png") {
      EXPECT_EQ(pair["error"]["code"], "no_face");
      ++failed;
      continue;
    }
    ASSERT_FALSE(pair.contains("error"));
    const std::string picture = pair["picture"];
    const cv::Mat strip = cv::imread((out / picture).string());
    ASSERT_FALSE(strip.empty()) << picture;
    EXPECT_EQ(strip.rows, 256);
    EXPECT_GT(strip.cols, 6 * 256);  // content, style and five renders
    for (const char* method : {"ours", "geometry_only", "strotss_2d"}) {
      const json& m = pair["methods"][method];
      const double identity = m["identity"]["similarity"];
      EXPECT_GT(identity, -1.0);
      EXPECT_LE(identity, 1.0 + 1e-9);
      EXPECT_LE(m["style"]["similarity"].get<double>(), 0.0);
      EXPECT_EQ(m["identity"]["choices"].size(), 2u);  // both contents
      const double check = m["identity_check"]["similarity"];
      EXPECT_GT(check, -1.0);
      EXPECT_LE(check, 1.0 + 1e-9);
      EXPECT_NE(check, identity);  // another network
      EXPECT_EQ(m["identity_check"]["choices"].size(), 2u);
      EXPECT_EQ(m["style"]["choices"].size(), 1u);
      EXPECT_TRUE(m["style"]["top1"].get<bool>());  // the only choice
    }
    EXPECT_GT(pair["seconds"]["texture_ours"].get<double>(), 0.0);
  }
  EXPECT_EQ(failed, 2);
  EXPECT_TRUE(fs::exists(out / "pairs" / "grace_hopper__messi5.png"));
  EXPECT_TRUE(fs::exists(out / "pairs" / "astronaut__messi5.png"));
  const cv::Mat sheet = cv::imread((out / "eval.png").string());
  EXPECT_EQ(sheet.rows, 2 * 256);
  for (const char* method : {"ours", "geometry_only", "strotss_2d"}) {
    const json& s = report["summary"][method];
    EXPECT_EQ(s["pairs"], 2);
    EXPECT_GT(s["identity_cos_mean"].get<double>(), 0.0);
    EXPECT_GT(s["identity_check_cos_mean"].get<double>(), 0.0);
    for (const char* rate : {"identity_top1", "identity_check_top1", "style_top1"}) {
      EXPECT_GE(s[rate].get<double>(), 0.0);
      EXPECT_LE(s[rate].get<double>(), 1.0);
    }
    EXPECT_EQ(s["style_top1"], 1.0);
    EXPECT_GT(s["style_distance_mean"].get<double>(), 0.0);
  }
  // The likeness floor: each method's identity against the geometry-only result's, per pair,
  // counted and its worst pair named.
  EXPECT_FALSE(report["summary"]["geometry_only"].contains("identity_above_floor"));
  for (const char* method : {"ours", "strotss_2d"}) {
    const json& s = report["summary"][method];
    int above = 0;
    double worst = 1e9;
    std::string worst_pair;
    for (const json& pair : report["pairs"]) {
      if (pair.contains("error")) continue;
      const double ratio = pair["methods"][method]["identity"]["similarity"].get<double>() /
                           pair["methods"]["geometry_only"]["identity"]["similarity"].get<double>();
      EXPECT_DOUBLE_EQ(pair["methods"][method]["identity_ratio"].get<double>(), ratio);
      above += ratio >= report["parameters"]["identity_ratio_bar"].get<double>();
      if (ratio < worst) {
        worst = ratio;
        worst_pair = pair["content"].get<std::string>();
      }
    }
    EXPECT_EQ(s["identity_above_floor"], above) << method;
    EXPECT_DOUBLE_EQ(s["identity_ratio_worst"].get<double>(), worst) << method;
    EXPECT_EQ(s["identity_ratio_worst_pair"].get<std::string>().rfind(
                  fs::path(worst_pair).stem().string() + " x ", 0),
              0u)
        << s.dump();
  }
  EXPECT_NE(r.output.find("ours: identity >= 0.90x the geometry-only result's on "),
            std::string::npos)
      << r.output;

  // The same seed gives the same numbers: one pair again, on its own.
  const fs::path again = root_ / "again";
  const ProcessResult r2 =
      p3d::testing::run_portrait3d("eval" + dirs() + " --out " + again.string() + " --preset fast" +
                                       kTiny + " --pair grace_hopper:messi5.jpg",
                                   kEnv);
  ASSERT_EQ(r2.status, 0) << r2.output;
  const json second = read_json(again / "eval.json");
  ASSERT_EQ(second["pairs"].size(), 1u);
  json first;
  for (const json& pair : report["pairs"]) {
    if (pair["content"] == "grace_hopper.jpg" && pair["style"] == "messi5.jpg") first = pair;
  }
  for (const char* method : {"ours", "geometry_only", "strotss_2d"}) {
    for (const char* part : {"identity", "style"}) {
      EXPECT_DOUBLE_EQ(second["pairs"][0]["methods"][method][part]["similarity"].get<double>(),
                       first["methods"][method][part]["similarity"].get<double>())
          << method << " " << part;
    }
  }

  // --no-2d leaves the baseline out everywhere and changes nothing else.
  const fs::path no2d = root_ / "no2d";
  const ProcessResult r3 =
      p3d::testing::run_portrait3d("eval" + dirs() + " --out " + no2d.string() + " --preset fast" +
                                       kTiny + " --pair grace_hopper:messi5.jpg --no-2d",
                                   kEnv);
  ASSERT_EQ(r3.status, 0) << r3.output;
  EXPECT_EQ(r3.output.find("2D STROTSS"), std::string::npos) << r3.output;
  const json third = read_json(no2d / "eval.json");
  EXPECT_FALSE(third["summary"].contains("strotss_2d"));
  const json& methods = third["pairs"][0]["methods"];
  EXPECT_FALSE(methods.contains("strotss_2d"));
  EXPECT_DOUBLE_EQ(methods["ours"]["style"]["similarity"].get<double>(),
                   first["methods"]["ours"]["style"]["similarity"].get<double>());
  EXPECT_LT(cv::imread((no2d / "pairs" / "grace_hopper__messi5.png").string()).cols,
            cv::imread((again / "pairs" / "grace_hopper__messi5.png").string()).cols);
}

TEST_F(EvalCommand, LikenessSweepPlotsStyleAndIdentityAgainstTheControl) {
  if (!have_photos()) GTEST_SKIP() << "test photos not installed (deploy/install_test_data.sh)";
  fs::copy_file(kPhotos / "grace_hopper.jpg", root_ / "content" / "grace_hopper.jpg");
  fs::copy_file(kPhotos / "astronaut.png", root_ / "content" / "astronaut.png");
  fs::copy_file(kPhotos / "messi5.jpg", root_ / "style" / "messi5.jpg");
  const fs::path out = root_ / "out";
  const std::string base = "eval" + dirs() + " --out " + out.string() + " --preset fast" + kTiny;
  for (const char* bad : {"1", "2,1", "0.5,x", "0,1", "1,11"}) {
    const ProcessResult r = p3d::testing::run_portrait3d(base + " --likeness-sweep " + bad, kEnv);
    EXPECT_EQ(r.status, 1) << bad;
    EXPECT_NE(r.output.find("[invalid_argument]: "), std::string::npos) << bad << r.output;
  }
  const ProcessResult r =
      p3d::testing::run_portrait3d(base +
                                       " --iterations 16 --pair grace_hopper:messi5 --pair "
                                       "astronaut:messi5 --likeness-sweep 0.1,4",
                                   kEnv);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_NE(r.output.find("content_weight 0.1"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("[likeness 4] [eval 2/2]"), std::string::npos) << r.output;
  const json tradeoff = read_json(out / "tradeoff.json");
  EXPECT_EQ(tradeoff["control"], "content_weight");
  ASSERT_EQ(tradeoff["points"].size(), 2u);
  for (const json& point : tradeoff["points"]) {
    const json report = read_json(out / point["report"].get<std::string>());
    EXPECT_EQ(report["parameters"]["params"]["content_weight"], point["content_weight"]);
    EXPECT_EQ(report["summary"]["ours"], point["ours"]);
    EXPECT_FALSE(report["summary"].contains("strotss_2d"));
  }
  // More likeness keeps the photo's face closer; less lets the style in.
  const json& low = tradeoff["points"][0]["ours"];
  const json& high = tradeoff["points"][1]["ours"];
  EXPECT_GT(high["identity_cos_mean"].get<double>(), low["identity_cos_mean"].get<double>());
  EXPECT_GT(high["style_distance_mean"].get<double>(), low["style_distance_mean"].get<double>());
  const cv::Mat plot = cv::imread((out / "tradeoff.png").string());
  ASSERT_FALSE(plot.empty());
  EXPECT_GT(plot.cols, plot.rows);
}

}  // namespace
