// End-to-end: the real portrait3d binary on a photo and on inputs it must refuse.

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/run_process.h"

namespace p3d::face {
namespace {

namespace fs = std::filesystem;
using testing::run_portrait3d;

const fs::path kPhoto = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos" / "grace_hopper.jpg";

fs::path temp_path(const std::string& name) {
  return fs::temp_directory_path() / ("p3d_landmarks_test_" + name);
}

size_t line_count(const std::string& text) {
  size_t lines = 0;
  for (char c : text) lines += c == '\n';
  return lines;
}

TEST(LandmarksCommand, WritesJsonAndOverlayForAPhoto) {
  ASSERT_TRUE(fs::exists(kPhoto)) << "run deploy/install_test_data.sh";
  const fs::path out = temp_path("out.json"), overlay = temp_path("overlay.png");
  fs::remove(out);
  fs::remove(overlay);
  const auto r = run_portrait3d("landmarks " + kPhoto.string() + " --out " + out.string() +
                                " --overlay " + overlay.string());
  ASSERT_EQ(r.status, 0) << r.output;
  std::ifstream in(out);
  const nlohmann::json json = nlohmann::json::parse(in);
  EXPECT_EQ(json["image"]["width"], 512);
  EXPECT_EQ(json["image"]["height"], 600);
  ASSERT_EQ(json["faces"].size(), 1u);
  const auto& face = json["faces"][0];
  EXPECT_EQ(face["detector"], "blazeface+facemesh+dlib68");
  ASSERT_EQ(face["landmarks68"].size(), 68u);
  ASSERT_EQ(face["mesh468"].size(), 468u);
  EXPECT_EQ(face["mesh468"][0].size(), 3u);
  const auto& box = face["box"];
  const double nose_x = face["landmarks68"][30][0];
  EXPECT_GT(nose_x, box[0].get<double>());
  EXPECT_LT(nose_x, box[0].get<double>() + box[2].get<double>());
  for (const char* key : {"model_load", "detection", "landmarks", "mesh"}) {
    EXPECT_GE(json["timings_ms"][key].get<double>(), 0.0) << key;
  }
  const cv::Mat drawn = cv::imread(overlay.string());
  EXPECT_EQ(drawn.cols, 512);
  EXPECT_EQ(drawn.rows, 600);
  fs::remove(out);
  fs::remove(overlay);
}

TEST(LandmarksCommand, ReportsTheHeadPoseAJobFinds) {
  ASSERT_TRUE(fs::exists(kPhoto)) << "run deploy/install_test_data.sh";
  const fs::path style = kPhoto.parent_path() / "messi5.jpg";
  const fs::path dir = temp_path("geometry");
  fs::remove_all(dir);
  auto r = run_portrait3d("--log-level off landmarks " + kPhoto.string());
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json face = nlohmann::json::parse(r.output)["faces"][0];
  r = run_portrait3d("--log-level off geometry --content " + kPhoto.string() + " --style " +
                     style.string() + " --out " + dir.string());
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json job =
      nlohmann::json::parse(std::ifstream(dir / "landmarks.json"))["content"];
  for (const char* angle : {"yaw_deg", "pitch_deg", "roll_deg"}) {
    EXPECT_DOUBLE_EQ(face["pose"][angle].get<double>(), job["pose"][angle].get<double>()) << angle;
    EXPECT_TRUE(face["mesh_pose"][angle].is_number()) << angle;
  }
  EXPECT_EQ(face["pose_rounds"], job["pose_rounds"]);
  fs::remove_all(dir);
}

TEST(LandmarksCommand, StdoutIsJsonWhenNoOutFile) {
  ASSERT_TRUE(fs::exists(kPhoto));
  // --no-mesh skips the mesh where dlib alone gives the points (the default path needs it).
  const auto r =
      run_portrait3d("--log-level off landmarks " + kPhoto.string() + " --method dlib --no-mesh");
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json json = nlohmann::json::parse(r.output);
  EXPECT_EQ(json["faces"][0]["landmarks68"].size(), 68u);
  EXPECT_TRUE(json["faces"][0]["mesh468"].empty());
  EXPECT_FALSE(json["faces"][0].contains("pose"));  // refining the pose needs the mesh
}

TEST(LandmarksCommand, RefusesNonImagesAndFacelessImagesInOneLine) {
  const fs::path text = temp_path("not_an_image.jpg");
  std::ofstream(text) << "this is not an image\n";
  auto r = run_portrait3d("landmarks " + text.string());
  EXPECT_NE(r.status, 0);
  EXPECT_EQ(line_count(r.output), 1u) << r.output;
  EXPECT_NE(r.output.find("invalid_image"), std::string::npos) << r.output;

  r = run_portrait3d("landmarks " + temp_path("missing.png").string());
  EXPECT_NE(r.status, 0);
  EXPECT_EQ(line_count(r.output), 1u) << r.output;

  const fs::path blank = temp_path("blank.png");
  cv::imwrite(blank.string(), cv::Mat(256, 256, CV_8UC3, cv::Scalar::all(90)));
  r = run_portrait3d("--log-level off landmarks " + blank.string());
  EXPECT_NE(r.status, 0);
  EXPECT_EQ(line_count(r.output), 1u) << r.output;
  EXPECT_NE(r.output.find("no_face"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(blank.string()), std::string::npos) << r.output;
  fs::remove(text);
  fs::remove(blank);
}

TEST(LandmarksCommand, SuppliedLandmarksFileIsUsed) {
  ASSERT_TRUE(fs::exists(kPhoto));
  const fs::path marks = temp_path("marks.txt");
  {
    std::ofstream out(marks);
    for (int i = 0; i < 68; ++i) out << 150 + 3 * i << " " << 200 + (i % 17) * 10 << "\n";
  }
  const auto r = run_portrait3d("--log-level off landmarks " + kPhoto.string() +
                                " --no-mesh --landmarks " + marks.string());
  ASSERT_EQ(r.status, 0) << r.output;
  const nlohmann::json json = nlohmann::json::parse(r.output);
  EXPECT_EQ(json["faces"][0]["detector"], "supplied");
  EXPECT_EQ(json["faces"][0]["landmarks68"][5][0].get<double>(), 165.0);
  EXPECT_EQ(json["faces"][0]["landmarks68"][5][1].get<double>(), 250.0);
  fs::remove(marks);
}

}  // namespace
}  // namespace p3d::face
