// Static checks of the Dockerfile (no Docker engine runs on these machines): a build stage that
// installs and builds through the deploy/ scripts, and a final stage, the image, that holds only
// the runtime: the packages of deploy/runtime-packages.txt (exactly those owning the libraries
// the built binary links), the binary, the web app, models and assets. The image runs
// unprivileged, keeps data in a volume, has a health check and exposes the port it listens on.

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "tests/support/run_process.h"

namespace {

namespace fs = std::filesystem;
const fs::path kRoot = P3D_SOURCE_DIR;

// Instructions with their continuation lines joined; comments dropped.
std::vector<std::string> instructions(const fs::path& file) {
  std::ifstream in(file);
  std::vector<std::string> out;
  std::string line, current;
  while (std::getline(in, line)) {
    if (current.empty() && (line.empty() || line[0] == '#')) continue;
    const bool continued = !line.empty() && line.back() == '\\';
    current += continued ? line.substr(0, line.size() - 1) : line;
    if (!continued) out.push_back(current), current.clear();
  }
  return out;
}

std::vector<std::string> with_keyword(const std::vector<std::string>& lines,
                                      const std::string& kw) {
  std::vector<std::string> out;
  for (const std::string& l : lines) {
    if (l.compare(0, kw.size() + 1, kw + " ") == 0) out.push_back(l.substr(kw.size() + 1));
  }
  return out;
}

// The stages, each from its FROM line on; the last one is the image.
std::vector<std::vector<std::string>> stages(const std::vector<std::string>& lines) {
  std::vector<std::vector<std::string>> out;
  for (const std::string& l : lines) {
    if (l.compare(0, 5, "FROM ") == 0) out.emplace_back();
    if (!out.empty()) out.back().push_back(l);
  }
  return out;
}

std::vector<std::string> image_stage() {
  const auto all = stages(instructions(kRoot / "Dockerfile"));
  return all.empty() ? std::vector<std::string>{} : all.back();
}

// A package list of deploy/: one name a line, '#' comments.
// The packages of a list; with `linked_only`, those above its "# --- not linked" line.
std::set<std::string> package_list(const fs::path& file, bool linked_only = false) {
  std::ifstream in(file);
  std::set<std::string> out;
  for (std::string line; std::getline(in, line);) {
    line = std::regex_replace(line, std::regex(R"(^\s+|\s+$)"), "");
    if (linked_only && line.rfind("# --- not linked", 0) == 0) break;
    if (!line.empty() && line[0] != '#') out.insert(line);
  }
  return out;
}

std::string env_value(const std::vector<std::string>& lines, const std::string& name) {
  const std::regex re(name + "=([^ ]+)");
  std::smatch m;
  for (const std::string& l : with_keyword(lines, "ENV")) {
    if (std::regex_search(l, m, re)) return m[1];
  }
  return "";
}

TEST(DockerfileTest, BuildsThroughTheDeployScriptsOnDebian12) {
  const auto lines = instructions(kRoot / "Dockerfile");
  const auto all = stages(lines);
  ASSERT_EQ(all.size(), 2u) << "a build stage and the image";
  EXPECT_EQ(lines[0], all[0][0]) << "nothing before the first FROM";
  EXPECT_TRUE(std::regex_match(all[0][0], std::regex("FROM debian:(12|bookworm)(-slim)? AS build")))
      << all[0][0];
  EXPECT_TRUE(std::regex_match(all[1][0], std::regex("FROM debian:(12|bookworm)(-slim)?")))
      << all[1][0];
  const std::regex script(R"(deploy/[a-z_]+\.sh)");
  for (const std::string& run : with_keyword(lines, "RUN")) {
    // Packages come from the deploy lists only: one source of truth.
    EXPECT_EQ(run.find("apt-get install"), std::string::npos) << run;
    for (std::sregex_iterator it(run.begin(), run.end(), script), end; it != end; ++it) {
      const fs::path used = kRoot / it->str();
      EXPECT_TRUE(fs::exists(used)) << used;
      EXPECT_NE(fs::status(used).permissions() & fs::perms::owner_exec, fs::perms::none) << used;
    }
  }
  bool setup = false;
  for (const std::string& run : with_keyword(all[0], "RUN")) {
    setup |= run.find("deploy/setup.sh") != std::string::npos;
  }
  EXPECT_TRUE(setup) << "the build stage must be set up by deploy/setup.sh";
}

// The image gets the build's outputs and its runtime packages, and builds nothing itself.
TEST(DockerfileTest, TheImageHoldsOnlyTheRuntime) {
  const auto image = image_stage();
  bool runtime_packages = false;
  for (const std::string& run : with_keyword(image, "RUN")) {
    for (const char* building : {"setup.sh", "build.sh", "cmake", "npm", "install_assets"}) {
      EXPECT_EQ(run.find(building), std::string::npos) << run;
    }
    runtime_packages |= std::regex_search(
        run, std::regex(R"(deploy/install_packages\.sh --no-node deploy/runtime-packages\.txt)"));
    EXPECT_FALSE(std::regex_search(run, std::regex(R"(deploy/(test-)?packages\.txt)")))
        << "the build's packages in the image: " << run;
  }
  EXPECT_TRUE(runtime_packages) << "the image installs deploy/runtime-packages.txt, no Node.js";
  for (const std::string& pkg : package_list(kRoot / "deploy" / "runtime-packages.txt")) {
    EXPECT_FALSE(std::regex_search(pkg, std::regex(R"(-dev$|^build-essential$|^cmake$|^nodejs$)")))
        << pkg << " is for building";
  }
  // What the image holds of the build stage: COPY --from=build to the same path.
  const auto workdirs = with_keyword(image, "WORKDIR");
  ASSERT_EQ(workdirs.size(), 1u);
  const fs::path workdir = workdirs[0];
  std::set<std::string> copied;
  for (const std::string& copy : with_keyword(image, "COPY")) {
    std::smatch m;
    if (!std::regex_match(copy, m, std::regex(R"(--from=build (\S+) (\S+))"))) continue;
    const fs::path dest = workdir / m[2].str();
    EXPECT_EQ(m[1].str(), dest.string()) << "the build's path as the image's: " << copy;
    copied.insert(dest.string());
  }
  for (const char* needed : {"build/portrait3d", "build/web", "models", "assets"}) {
    EXPECT_TRUE(copied.count((workdir / needed).string())) << needed << " is not copied";
  }
  const auto entry = with_keyword(image, "ENTRYPOINT");
  ASSERT_EQ(entry.size(), 1u);
  std::smatch exe;
  ASSERT_TRUE(std::regex_match(entry[0], exe, std::regex(R"re(\["([^"]+)"\])re"))) << entry[0];
  EXPECT_TRUE(copied.count(exe[1])) << exe[1] << " is not copied from the build";
  EXPECT_EQ(env_value(image, "PORTRAIT3D_ASSETS_DIR"), (workdir / "assets").string());
}

// deploy/runtime-packages.txt is exactly the Debian packages owning the shared libraries the
// built binary links directly (its NEEDED entries, as the loader resolves them here): one
// missing and the image's binary does not start; one more is dead weight. Each of these runtime
// packages depends on those of the libraries it links in turn.
TEST(DockerfileTest, RuntimePackagesOwnTheLibrariesTheBinaryLinks) {
  using p3d::testing::run_process;
  const std::string binary = std::string(P3D_BINARY_DIR) + "/portrait3d";
  ASSERT_TRUE(fs::exists(binary)) << binary;
  const auto elf = run_process("readelf -d '" + binary + "'");
  ASSERT_EQ(elf.status, 0) << elf.output;
  std::vector<std::string> needed;
  const std::regex needed_re(R"(\(NEEDED\)\s+Shared library: \[([^\]]+)\])");
  for (std::sregex_iterator it(elf.output.begin(), elf.output.end(), needed_re), end; it != end;
       ++it) {
    needed.push_back((*it)[1]);
  }
  ASSERT_FALSE(needed.empty()) << elf.output;
  const auto ldd = run_process("ldd '" + binary + "'");
  ASSERT_EQ(ldd.status, 0) << ldd.output;
  std::map<std::string, std::string> resolved;  // soname -> path
  const std::regex ldd_re(R"((\S+) => (/\S+))");
  for (std::sregex_iterator it(ldd.output.begin(), ldd.output.end(), ldd_re), end; it != end;
       ++it) {
    resolved[(*it)[1]] = (*it)[2];
  }
  const std::regex owner_re(R"(^([a-z0-9][a-z0-9+.-]*)(:[a-z0-9]+)?: )");
  std::set<std::string> owners;
  for (const std::string& soname : needed) {
    ASSERT_TRUE(resolved.count(soname)) << soname << " not found by ldd:\n" << ldd.output;
    // dpkg knows a file by the path its package ships: behind alternatives' symlinks (BLAS), and
    // with or without /usr in front on a merged-/usr system.
    const std::string real = fs::canonical(resolved[soname]).string();
    std::vector<std::string> candidates = {resolved[soname], real};
    for (const std::string& p : std::vector<std::string>(candidates)) {
      candidates.push_back(p.compare(0, 5, "/usr/") == 0 ? p.substr(4) : "/usr" + p);
    }
    std::string owner;
    for (const std::string& path : candidates) {
      const auto found = run_process("dpkg -S '" + path + "'");
      std::smatch m;
      if (found.status == 0 && std::regex_search(found.output, m, owner_re)) {
        owner = m[1];
        break;
      }
    }
    EXPECT_FALSE(owner.empty()) << soname << " (" << real << ") belongs to no Debian package";
    if (!owner.empty()) owners.insert(owner);
  }
  const std::set<std::string> listed =
      package_list(kRoot / "deploy" / "runtime-packages.txt", true);
  for (const std::string& p : owners) EXPECT_TRUE(listed.count(p)) << p << " is not listed";
  for (const std::string& p : listed) {
    EXPECT_TRUE(owners.count(p)) << p << " owns no library the binary links";
  }
}

TEST(DockerfileTest, RunsUnprivilegedWithDataInAVolumeAHealthCheckAndThePort) {
  const auto lines = image_stage();  // only the last stage's settings are the image's
  const auto users = with_keyword(lines, "USER");
  ASSERT_FALSE(users.empty());
  EXPECT_NE(users.back(), "root");
  EXPECT_NE(users.back(), "0");
  const std::string data_dir = env_value(lines, "PORTRAIT3D_DATA_DIR");
  ASSERT_FALSE(data_dir.empty());
  const auto volumes = with_keyword(lines, "VOLUME");
  ASSERT_EQ(volumes.size(), 1u);
  EXPECT_NE(volumes[0].find("\"" + data_dir + "\""), std::string::npos) << volumes[0];
  const std::string port = env_value(lines, "PORTRAIT3D_PORT");
  ASSERT_FALSE(port.empty());
  EXPECT_EQ(with_keyword(lines, "EXPOSE"), std::vector<std::string>{port});
  EXPECT_EQ(env_value(lines, "PORTRAIT3D_HOST"), "0.0.0.0");  // reachable from outside
  const auto health = with_keyword(lines, "HEALTHCHECK");
  ASSERT_EQ(health.size(), 1u);
  EXPECT_NE(health[0].find("/healthz"), std::string::npos);
  EXPECT_NE(health[0].find(port), std::string::npos);
  const auto entry = with_keyword(lines, "ENTRYPOINT");
  ASSERT_EQ(entry.size(), 1u);
  EXPECT_NE(entry[0].find("portrait3d"), std::string::npos);
  EXPECT_EQ(with_keyword(lines, "CMD"), std::vector<std::string>{"[\"serve\"]"});
}

TEST(DockerfileTest, BuildOutputsAndDataStayOutOfTheContext) {
  std::ifstream in(kRoot / ".dockerignore");
  std::stringstream text;
  text << in.rdbuf();
  for (const std::string entry : {"\nbuild\n", "\ndata\n", "\nassets\n", "**/node_modules"}) {
    EXPECT_NE(text.str().find(entry), std::string::npos) << entry;
  }
}

}  // namespace
