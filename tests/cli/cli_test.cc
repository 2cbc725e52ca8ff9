// Runs the real portrait3d executable and checks its exit status and messages.

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "tests/support/run_process.h"

namespace {

using p3d::testing::ProcessResult;
ProcessResult run(const std::string& args, const std::string& env = "") {
  return p3d::testing::run_portrait3d(args, env);
}

TEST(Cli, NoCommandPrintsUsage) {
  const ProcessResult r = run("");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("usage: portrait3d"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("assets"), std::string::npos) << r.output;
}

TEST(Cli, UnknownCommandIsRejected) {
  const ProcessResult r = run("frobnicate");
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.output.find("unknown command 'frobnicate'"), std::string::npos) << r.output;
}

TEST(Cli, UnknownFlagIsOneLineError) {
  const ProcessResult r = run("assets --bogus");
  EXPECT_EQ(r.status, 1);
  EXPECT_EQ(r.output, "portrait3d: error [invalid_argument]: unknown flag --bogus\n");
}

TEST(Cli, BadLogLevelIsRejected) {
  const ProcessResult r = run("--log-level loud assets");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("unknown log level 'loud'"), std::string::npos) << r.output;
}

TEST(Cli, GlobalFlagsHaveEnvironmentVariables) {
  ProcessResult r = run("assets", "PORTRAIT3D_LOG_LEVEL=loud");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("PORTRAIT3D_LOG_LEVEL: unknown log level 'loud'"), std::string::npos)
      << r.output;
  r = run("assets", "PORTRAIT3D_THREADS=many");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("PORTRAIT3D_THREADS"), std::string::npos) << r.output;
  // The flag wins over the variable.
  r = run("--log-level info assets", "PORTRAIT3D_LOG_LEVEL=loud");
  EXPECT_EQ(r.status, 0) << r.output;
  r = run("assets", "PORTRAIT3D_THREADS=1 PORTRAIT3D_LOG_LEVEL=warn");
  EXPECT_EQ(r.status, 0) << r.output;
}

TEST(Cli, OpenMpSpinsBrieflyUnlessTheUserSetsIt) {
  // libgomp prints the settings it started with; the executable sets them before libgomp starts.
  ProcessResult r = run("help", "OMP_DISPLAY_ENV=verbose");
  EXPECT_NE(r.output.find("GOMP_SPINCOUNT = '1000'"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("OMP_WAIT_POLICY = 'ACTIVE'"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("usage: portrait3d"), std::string::npos) << r.output;
  r = run("help", "OMP_DISPLAY_ENV=verbose GOMP_SPINCOUNT=300000");
  EXPECT_NE(r.output.find("GOMP_SPINCOUNT = '300000'"), std::string::npos) << r.output;
}

TEST(Cli, InstalledAssetsVerify) {
  const ProcessResult r = run("assets");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_EQ(r.output.find("FAILED"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("human/facemesh.bin"), std::string::npos) << r.output;
}

TEST(Cli, MissingAssetsNameTheSetupCommand) {
  const auto empty = std::filesystem::temp_directory_path() / "p3d_cli_empty_assets";
  std::filesystem::create_directories(empty);
  const ProcessResult r = run("assets", "PORTRAIT3D_ASSETS_DIR=" + empty.string());
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.output.find("FAILED   dlib/shape_predictor_68_face_landmarks.dat"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("deploy/setup.sh"), std::string::npos) << r.output;
  std::filesystem::remove_all(empty);
}

}  // namespace
