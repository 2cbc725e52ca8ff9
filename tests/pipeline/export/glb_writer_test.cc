#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <string>

#include <unistd.h>

#include <gtest/gtest.h>
#include <tiny_gltf.h>

#include "pipeline/export/glb_writer.h"
#include "pipeline/geometry/face_topology.h"
#include "proto/error.h"
#include "tests/pipeline/geometry/synthetic_face.h"

namespace p3d::exporter {
namespace {

render::Mesh face_mesh() {
  const geometry::FaceTopology t = geometry::load_face_topology();
  const geometry::Subdivision s = geometry::subdivide(t.faces, geometry::kFaceMeshPoints, 1);
  return geometry::dense_face_mesh(s, t.uv, geometry::testing::dome_points(t));
}

cv::Mat texture() {
  return geometry::testing::synthetic_photo(256, 256);
}

// The .glb read back by tinygltf; a failure to load fails the test.
tinygltf::Model read_back(const std::string& bytes) {
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  EXPECT_TRUE(loader.LoadBinaryFromMemory(&model, &err, &warn,
                                          reinterpret_cast<const unsigned char*>(bytes.data()),
                                          static_cast<unsigned>(bytes.size())))
      << err;
  return model;
}

TEST(GlbWriterTest, ReadsBackAsAMetreSizedUnlitFaceLookingAtPlusZ) {
  const render::Mesh mesh = face_mesh();
  const std::string bytes = glb_bytes(mesh, texture());
  ASSERT_GT(bytes.size(), 12u);
  EXPECT_EQ(bytes.substr(0, 4), "glTF");
  const tinygltf::Model model = read_back(bytes);
  ASSERT_EQ(model.meshes.size(), 1u);
  const tinygltf::Primitive& prim = model.meshes[0].primitives.at(0);
  const tinygltf::Accessor& pos = model.accessors[prim.attributes.at("POSITION")];
  EXPECT_EQ(pos.count, static_cast<size_t>(mesh.vertices.rows()));
  EXPECT_EQ(model.accessors[prim.indices].count, static_cast<size_t>(mesh.faces.size()));
  EXPECT_TRUE(prim.attributes.count("NORMAL"));
  EXPECT_TRUE(prim.attributes.count("TEXCOORD_0"));
  // 0.2 m across, centred, the nose (front) towards +z, the forehead up.
  const double width = pos.maxValues[0] - pos.minValues[0];
  const double height = pos.maxValues[1] - pos.minValues[1];
  EXPECT_NEAR(std::max(width, height), 0.2, 1e-6);
  EXPECT_NEAR(pos.maxValues[1] + pos.minValues[1], 0.0, 1e-6);
  const auto* p = reinterpret_cast<const float*>(model.buffers[0].data.data() +
                                                 model.bufferViews[pos.bufferView].byteOffset);
  const int forehead = 10, chin = 152, nose_tip = 4;
  EXPECT_GT(p[3 * forehead + 1], p[3 * chin + 1]);
  EXPECT_GT(p[3 * nose_tip + 2], p[3 * forehead + 2]);
  const tinygltf::Accessor& nrm = model.accessors[prim.attributes.at("NORMAL")];
  const auto* nz = reinterpret_cast<const float*>(model.buffers[0].data.data() +
                                                  model.bufferViews[nrm.bufferView].byteOffset);
  EXPECT_GT(nz[3 * nose_tip + 2], 0.9f);
  // The texture is a PNG in a bufferView, the material unlit.
  ASSERT_EQ(model.images.size(), 1u);
  EXPECT_EQ(model.images[0].mimeType, "image/png");
  EXPECT_GE(model.images[0].bufferView, 0);
  EXPECT_TRUE(model.images[0].uri.empty());
  EXPECT_EQ(model.images[0].width, 256);
  ASSERT_EQ(model.materials.size(), 1u);
  EXPECT_TRUE(model.materials[0].extensions.count("KHR_materials_unlit"));
  EXPECT_EQ(model.materials[0].pbrMetallicRoughness.baseColorTexture.index, 0);
}

TEST(GlbWriterTest, RejectsBadInput) {
  const render::Mesh mesh = face_mesh();
  EXPECT_THROW(glb_bytes(mesh, cv::Mat()), Error);
  GlbOptions options;
  options.face_size_m = 0;
  EXPECT_THROW(glb_bytes(mesh, texture(), options), Error);
  render::Mesh broken = mesh;
  broken.uv.conservativeResize(3, 2);
  EXPECT_THROW(glb_bytes(broken, texture()), Error);
  EXPECT_THROW(write_glb("/nonexistent-dir/x.glb", mesh, texture()), Error);
}

// A mesh with two morph targets (one moves the chin down, one widens the face) and an
// animation of their weights and of the head's rotation, plus a second single-target clip.
GlbOptions animated_options(const render::Mesh& mesh) {
  GlbOptions options;
  render::Vertices down = render::Vertices::Zero(mesh.vertices.rows(), 3);
  render::Vertices wide = down;
  for (Eigen::Index i = 0; i < down.rows(); ++i) {
    down(i, 1) = mesh.vertices(i, 1) > 256 ? 20 : 0;  // pixels, y down
    wide(i, 0) = 0.1 * (mesh.vertices(i, 0) - 256);
  }
  options.targets = {{"mouth_open", down}, {"wide", wide}};
  Animation clip{"reenactment", {0, 0.04, 0.08}, {{0, 0}, {1, 0}, {0.5, 1}}, {}};
  for (double yaw : {0.0, 10.0, -10.0}) {
    clip.rotations.emplace_back(Eigen::AngleAxisd(yaw * M_PI / 180, Eigen::Vector3d::UnitY()));
  }
  options.animations = {clip, {"expression:wide", {0, 1}, {{0, 0}, {0, 1}}, {}}};
  return options;
}

TEST(GlbWriterTest, MorphTargetsAndAnimationsReadBack) {
  const render::Mesh mesh = face_mesh();
  const tinygltf::Model model = read_back(glb_bytes(mesh, texture(), animated_options(mesh)));
  const tinygltf::Mesh& m = model.meshes.at(0);
  ASSERT_EQ(m.primitives.at(0).targets.size(), 2u);
  EXPECT_EQ(m.weights, (std::vector<double>{0, 0}));
  ASSERT_TRUE(m.extras.Has("targetNames"));
  EXPECT_EQ(m.extras.Get("targetNames").Get(0).Get<std::string>(), "mouth_open");
  // The chin target moves vertices down in glTF's frame (y up): scale 0.2 m over the extent.
  const tinygltf::Accessor& d = model.accessors[m.primitives[0].targets[0].at("POSITION")];
  EXPECT_LT(d.minValues[1], -1e-3);
  EXPECT_NEAR(d.maxValues[1], 0.0, 1e-9);
  ASSERT_EQ(model.animations.size(), 2u);
  const tinygltf::Animation& a = model.animations[0];
  EXPECT_EQ(a.name, "reenactment");
  ASSERT_EQ(a.channels.size(), 2u);
  EXPECT_EQ(a.channels[0].target_path, "weights");
  EXPECT_EQ(a.channels[1].target_path, "rotation");
  EXPECT_EQ(model.accessors[a.samplers[0].output].count, 6u);  // 3 keyframes x 2 targets
  EXPECT_EQ(model.accessors[a.samplers[1].output].count, 3u);
  EXPECT_NEAR(model.accessors[a.samplers[0].input].maxValues[0], 0.08, 1e-6);
  // A target of the wrong size and keyframes out of order are refused.
  GlbOptions bad = animated_options(mesh);
  bad.targets[0].displacement.conservativeResize(10, 3);
  EXPECT_THROW(glb_bytes(mesh, texture(), bad), Error);
  bad = animated_options(mesh);
  bad.animations[0].times = {0, 0.08, 0.04};
  EXPECT_THROW(glb_bytes(mesh, texture(), bad), Error);
}

// The Khronos validator (tests/node/node_modules/gltf-validator) must report no error, for the
// plain model and for one with morph targets and animations.
TEST(GlbWriterTest, KhronosValidatorReportsNoErrors) {
  const std::string node = P3D_NODE;
  const std::filesystem::path script = P3D_SOURCE_DIR "/tests/node/gltf_validate.mjs";
  if (node.empty() || node.find("NOTFOUND") != std::string::npos ||
      !std::filesystem::exists(P3D_SOURCE_DIR "/tests/node/node_modules/gltf-validator")) {
    GTEST_SKIP() << "node or gltf-validator not installed";
  }
  const render::Mesh mesh = face_mesh();
  for (const GlbOptions& options : {GlbOptions{}, animated_options(mesh)}) {
    const std::filesystem::path glb = std::filesystem::temp_directory_path() /
                                      ("p3d_export_test_" + std::to_string(getpid()) + ".glb");
    write_glb(glb, mesh, texture(), options);
    const std::string command = "'" + node + "' '" + script.string() + "' '" + glb.string() + "'";
    FILE* pipe = popen(command.c_str(), "r");
    ASSERT_NE(pipe, nullptr);
    std::string report;
    char chunk[512];
    while (size_t got = fread(chunk, 1, sizeof chunk, pipe)) report.append(chunk, got);
    const int status = pclose(pipe);
    std::filesystem::remove(glb);
    EXPECT_EQ(status, 0) << report;
    EXPECT_NE(report.find("\"errors\":0"), std::string::npos) << report;
    EXPECT_NE(report.find("KHR_materials_unlit"), std::string::npos) << report;
    std::cout << report;
  }
}

}  // namespace
}  // namespace p3d::exporter
