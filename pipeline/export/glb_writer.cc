#include "pipeline/export/glb_writer.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>
#include <vector>

#include <tiny_gltf.h>
#include <opencv2/imgcodecs.hpp>

#include "proto/error.h"

namespace p3d::exporter {
namespace {

constexpr int kArrayBuffer = 34962;         // GL_ARRAY_BUFFER
constexpr int kElementArrayBuffer = 34963;  // GL_ELEMENT_ARRAY_BUFFER
constexpr int kLinear = 9729, kLinearMipmapLinear = 9987, kClampToEdge = 33071;

// Appends bytes to the single buffer as a new bufferView, 4-byte aligned as glTF requires for
// float and uint32 data; returns the view's index.
int add_view(tinygltf::Model& model, const void* data, size_t bytes, int target) {
  std::vector<unsigned char>& buffer = model.buffers[0].data;
  buffer.resize((buffer.size() + 3) & ~size_t{3}, 0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buffer.size();
  view.byteLength = bytes;
  view.target = target;
  const auto* begin = static_cast<const unsigned char*>(data);
  buffer.insert(buffer.end(), begin, begin + bytes);
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& model, int view, int component, int type, size_t count,
                 std::vector<double> min = {}, std::vector<double> max = {}) {
  tinygltf::Accessor accessor;
  accessor.bufferView = view;
  accessor.componentType = component;
  accessor.type = type;
  accessor.count = count;
  accessor.minValues = std::move(min);
  accessor.maxValues = std::move(max);
  model.accessors.push_back(accessor);
  return static_cast<int>(model.accessors.size()) - 1;
}

}  // namespace

std::string glb_bytes(const render::Mesh& mesh, const cv::Mat& texture, const GlbOptions& options) {
  render::validate_mesh(mesh);
  if (texture.empty() || texture.type() != CV_8UC3) {
    throw Error(ErrorCode::kInvalidArgument, "glb export: texture must be 8-bit BGR");
  }
  if (!(options.face_size_m > 0)) {
    throw Error(ErrorCode::kInvalidArgument, "glb export: face size must be positive");
  }
  for (const MorphTarget& t : options.targets) {
    if (t.displacement.rows() != mesh.vertices.rows() || !t.displacement.allFinite()) {
      throw Error(ErrorCode::kInvalidArgument,
                  "glb export: morph target " + t.name + " must be finite, one row a vertex");
    }
  }
  for (const Animation& a : options.animations) {
    bool ok = !a.times.empty() && a.weights.size() == a.times.size() &&
              (a.rotations.empty() || a.rotations.size() == a.times.size());
    for (size_t i = 0; ok && i < a.times.size(); ++i) {
      ok = std::isfinite(a.times[i]) && (i == 0 || a.times[i] > a.times[i - 1]) &&
           a.weights[i].size() == options.targets.size();
    }
    if (!ok) {
      throw Error(ErrorCode::kInvalidArgument,
                  "glb export: animation " + a.name +
                      " needs increasing times and one weight per target at each");
    }
  }
  const Eigen::Vector3d lo = mesh.vertices.colwise().minCoeff().transpose();
  const Eigen::Vector3d hi = mesh.vertices.colwise().maxCoeff().transpose();
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  const double extent = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  if (!(extent > 0)) throw Error(ErrorCode::kInvalidArgument, "glb export: flat or empty mesh");
  const double scale = options.face_size_m / extent;

  // Photo frame (x right, y down, z away from the camera) to glTF (x right, y up, z towards
  // the viewer): a half turn about x, which keeps the winding counter-clockwise from the front.
  const auto n = static_cast<size_t>(mesh.vertices.rows());
  const render::Vertices normals = render::vertex_normals(mesh);
  std::vector<float> positions(3 * n), gl_normals(3 * n), uv(2 * n);
  std::vector<double> pmin(3, 1e300), pmax(3, -1e300);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = (mesh.vertices.row(i).transpose() - centre) * scale;
    const float gl[3] = {static_cast<float>(p.x()), static_cast<float>(-p.y()),
                         static_cast<float>(-p.z())};
    for (int k = 0; k < 3; ++k) {
      positions[3 * i + k] = gl[k];
      pmin[k] = std::min(pmin[k], static_cast<double>(gl[k]));
      pmax[k] = std::max(pmax[k], static_cast<double>(gl[k]));
    }
    Eigen::Vector3d nn = normals.row(i).transpose();
    if (nn.squaredNorm() == 0) nn = Eigen::Vector3d(0, 0, -1);  // isolated vertex
    gl_normals[3 * i] = static_cast<float>(nn.x());
    gl_normals[3 * i + 1] = static_cast<float>(-nn.y());
    gl_normals[3 * i + 2] = static_cast<float>(-nn.z());
    // glTF's UV origin is the image's top-left corner, as in mesh.h.
    uv[2 * i] = static_cast<float>(mesh.uv(i, 0));
    uv[2 * i + 1] = static_cast<float>(mesh.uv(i, 1));
  }
  std::vector<uint32_t> indices(mesh.faces.size());
  for (Eigen::Index f = 0; f < mesh.faces.rows(); ++f) {
    for (int k = 0; k < 3; ++k) indices[3 * f + k] = static_cast<uint32_t>(mesh.faces(f, k));
  }
  std::vector<unsigned char> png;
  if (!cv::imencode(".png", texture, png)) {
    throw Error(ErrorCode::kInternal, "glb export: PNG encoding of the texture failed");
  }

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "portrait3d";
  model.buffers.emplace_back();
  const int pos_view = add_view(model, positions.data(), positions.size() * 4, kArrayBuffer);
  const int nrm_view = add_view(model, gl_normals.data(), gl_normals.size() * 4, kArrayBuffer);
  const int uv_view = add_view(model, uv.data(), uv.size() * 4, kArrayBuffer);
  const int idx_view = add_view(model, indices.data(), indices.size() * 4, kElementArrayBuffer);
  const int png_view = add_view(model, png.data(), png.size(), 0);  // no target: not vertex data

  tinygltf::Primitive primitive;
  primitive.mode = TINYGLTF_MODE_TRIANGLES;
  primitive.attributes["POSITION"] = add_accessor(model, pos_view, TINYGLTF_COMPONENT_TYPE_FLOAT,
                                                  TINYGLTF_TYPE_VEC3, n, pmin, pmax);
  primitive.attributes["NORMAL"] =
      add_accessor(model, nrm_view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n);
  primitive.attributes["TEXCOORD_0"] =
      add_accessor(model, uv_view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, n);
  primitive.indices = add_accessor(model, idx_view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT,
                                   TINYGLTF_TYPE_SCALAR, indices.size());
  primitive.material = 0;

  tinygltf::Image image;
  image.name = options.name + "_texture";
  image.mimeType = "image/png";
  image.bufferView = png_view;
  model.images.push_back(image);
  tinygltf::Sampler sampler;
  sampler.magFilter = kLinear;
  sampler.minFilter = kLinearMipmapLinear;
  sampler.wrapS = sampler.wrapT = kClampToEdge;
  model.samplers.push_back(sampler);
  tinygltf::Texture tex;
  tex.source = 0;
  tex.sampler = 0;
  model.textures.push_back(tex);

  tinygltf::Material material;
  material.name = options.name + "_material";
  material.pbrMetallicRoughness.baseColorTexture.index = 0;
  material.pbrMetallicRoughness.metallicFactor = 0.0;
  material.pbrMetallicRoughness.roughnessFactor = 1.0;
  material.doubleSided = true;  // an open face shell: its back shows from behind
  material.extensions["KHR_materials_unlit"] = tinygltf::Value(tinygltf::Value::Object());
  model.materials.push_back(material);
  model.extensionsUsed.push_back("KHR_materials_unlit");

  // Morph targets: displacements through the same change of frame, without the translation.
  tinygltf::Value::Array target_names;
  for (const MorphTarget& t : options.targets) {
    std::vector<float> d(3 * n);
    std::vector<double> dmin(3, 1e300), dmax(3, -1e300);
    for (size_t i = 0; i < n; ++i) {
      const float gl[3] = {static_cast<float>(t.displacement(i, 0) * scale),
                           static_cast<float>(-t.displacement(i, 1) * scale),
                           static_cast<float>(-t.displacement(i, 2) * scale)};
      for (int k = 0; k < 3; ++k) {
        d[3 * i + k] = gl[k];
        dmin[k] = std::min(dmin[k], static_cast<double>(gl[k]));
        dmax[k] = std::max(dmax[k], static_cast<double>(gl[k]));
      }
    }
    const int view = add_view(model, d.data(), d.size() * 4, kArrayBuffer);
    primitive.targets.push_back(
        {{"POSITION", add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3,
                                   n, dmin, dmax)}});
    target_names.emplace_back(t.name);
  }

  tinygltf::Mesh gl_mesh;
  gl_mesh.name = options.name;
  gl_mesh.primitives.push_back(primitive);
  if (!options.targets.empty()) {
    gl_mesh.weights.assign(options.targets.size(), 0.0);
    tinygltf::Value::Object extras;
    extras["targetNames"] = tinygltf::Value(target_names);
    gl_mesh.extras = tinygltf::Value(extras);
  }
  model.meshes.push_back(gl_mesh);
  tinygltf::Node node;
  node.name = options.name;
  node.mesh = 0;
  model.nodes.push_back(node);

  // Animations: one sampler for the weights (every target's weight per keyframe, in order) and
  // one for the node's rotation, the mesh frame's rotation conjugated by the half turn about x.
  const auto add_floats = [&](const std::vector<float>& values, int type, size_t count,
                              std::vector<double> min = {}, std::vector<double> max = {}) {
    const int view = add_view(model, values.data(), values.size() * 4, 0);
    return add_accessor(model, view, TINYGLTF_COMPONENT_TYPE_FLOAT, type, count, std::move(min),
                        std::move(max));
  };
  for (const Animation& a : options.animations) {
    tinygltf::Animation animation;
    animation.name = a.name;
    const std::vector<float> times(a.times.begin(), a.times.end());
    const int input =
        add_floats(times, TINYGLTF_TYPE_SCALAR, times.size(), {a.times.front()}, {a.times.back()});
    const auto add_channel = [&](int output, const char* path) {
      tinygltf::AnimationSampler sampler;
      sampler.input = input;
      sampler.output = output;
      sampler.interpolation = "LINEAR";
      animation.samplers.push_back(sampler);
      tinygltf::AnimationChannel channel;
      channel.sampler = static_cast<int>(animation.samplers.size()) - 1;
      channel.target_node = 0;
      channel.target_path = path;
      animation.channels.push_back(channel);
    };
    if (!options.targets.empty()) {
      std::vector<float> weights;
      for (const auto& frame : a.weights) weights.insert(weights.end(), frame.begin(), frame.end());
      add_channel(add_floats(weights, TINYGLTF_TYPE_SCALAR, weights.size()), "weights");
    }
    if (!a.rotations.empty()) {
      const Eigen::Matrix3d flip = Eigen::Vector3d(1, -1, -1).asDiagonal();
      std::vector<float> quaternions;
      for (const Eigen::Quaterniond& q : a.rotations) {
        const Eigen::Quaterniond gl(flip * q.normalized().toRotationMatrix() * flip);
        for (double c : {gl.x(), gl.y(), gl.z(), gl.w()})
          quaternions.push_back(static_cast<float>(c));
      }
      add_channel(add_floats(quaternions, TINYGLTF_TYPE_VEC4, a.rotations.size()), "rotation");
    }
    model.animations.push_back(animation);
  }
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  std::ostringstream out;
  tinygltf::TinyGLTF writer;
  if (!writer.WriteGltfSceneToStream(&model, out, false, true)) {
    throw Error(ErrorCode::kInternal, "glb export: tinygltf could not serialise the model");
  }
  return out.str();
}

void write_glb(const std::filesystem::path& path, const render::Mesh& mesh, const cv::Mat& texture,
               const GlbOptions& options) {
  const std::string bytes = glb_bytes(mesh, texture, options);
  std::ofstream file(path, std::ios::binary);
  file.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!file) throw Error(ErrorCode::kInternal, "cannot write " + path.string());
}

}  // namespace p3d::exporter
