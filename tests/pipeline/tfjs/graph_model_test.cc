// Unit tests of the TF.js graph-model runtime on tiny models written by the tests themselves.
// Expected values are worked out by hand or by slow loops that follow TensorFlow's definitions.

#include "pipeline/tfjs/graph_model.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <thread>

#include <nlohmann/json.hpp>

#include "proto/error.h"

namespace p3d::tfjs {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::json;

std::string base64(const std::string& in) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8) | uint8_t(in[i + 2]);
    for (int s = 18; s >= 0; s -= 6) out += k[(v >> s) & 63];
  }
  if (i + 1 == in.size()) {
    uint32_t v = uint8_t(in[i]) << 16;
    out += std::string{k[v >> 18], k[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == in.size()) {
    uint32_t v = (uint8_t(in[i]) << 16) | (uint8_t(in[i + 1]) << 8);
    out += std::string{k[v >> 18], k[(v >> 12) & 63], k[(v >> 6) & 63], '='};
  }
  return out;
}

Json attr_s(const std::string& s) {
  return {{"s", base64(s)}};
}
Json attr_ints(const std::vector<int64_t>& v) {
  Json list = Json::array();
  for (int64_t x : v) list.push_back(std::to_string(x));
  return {{"list", {{"i", list}}}};
}
Json attr_strs(const std::vector<std::string>& v) {
  Json list = Json::array();
  for (const std::string& x : v) list.push_back(base64(x));
  return {{"list", {{"s", list}}}};
}

// Writes model.json + weights.bin in the TF.js graph-model format.
class TinyModel {
 public:
  void placeholder(const std::string& name, const std::vector<int64_t>& shape) {
    Json dims = Json::array();
    for (int64_t s : shape) dims.push_back({{"size", std::to_string(s)}});
    nodes_.push_back({{"name", name},
                      {"op", "Placeholder"},
                      {"attr", {{"shape", {{"shape", {{"dim", dims}}}}}}}});
  }
  void const_f32(const std::string& name, const torch::Tensor& t) {
    torch::Tensor c = t.to(torch::kFloat).contiguous();
    add_weight(name, c.sizes().vec(), "float32", Json(),
               std::string(static_cast<const char*>(c.data_ptr()), c.numel() * 4));
  }
  void const_f16_bits(const std::string& name, const std::vector<uint16_t>& bits) {
    add_weight(name, {static_cast<int64_t>(bits.size())}, "float32",
               {{"dtype", "float16"}, {"original_dtype", "float32"}},
               std::string(reinterpret_cast<const char*>(bits.data()), bits.size() * 2));
  }
  void const_i32(const std::string& name, const std::vector<int32_t>& v) {
    add_weight(name, {static_cast<int64_t>(v.size())}, "int32", Json(),
               std::string(reinterpret_cast<const char*>(v.data()), v.size() * 4));
  }
  void op(const std::string& name, const std::string& op, const std::vector<std::string>& inputs,
          const Json& attrs = Json::object()) {
    nodes_.push_back({{"name", name}, {"op", op}, {"input", inputs}, {"attr", attrs}});
  }
  fs::path write(const std::string& test_name) const {
    const fs::path dir = fs::temp_directory_path() / ("p3d_tfjs_test_" + test_name);
    fs::remove_all(dir);
    fs::create_directories(dir);
    Json model = {{"format", "graph-model"},
                  {"modelTopology", {{"node", nodes_}}},
                  {"weightsManifest", {{{"paths", {"weights.bin"}}, {"weights", specs_}}}}};
    std::ofstream(dir / "model.json") << model.dump();
    std::ofstream(dir / "weights.bin", std::ios::binary) << data_;
    return dir / "model.json";
  }

 private:
  void add_weight(const std::string& name, const std::vector<int64_t>& shape,
                  const std::string& dtype, const Json& quant, const std::string& bytes) {
    nodes_.push_back({{"name", name}, {"op", "Const"}});
    Json spec = {{"name", name}, {"shape", shape}, {"dtype", dtype}};
    if (!quant.is_null()) spec["quantization"] = quant;
    specs_.push_back(spec);
    data_ += bytes;
  }
  Json nodes_ = Json::array();
  Json specs_ = Json::array();
  std::string data_;
};

Json conv_attrs(const std::string& padding, int64_t stride,
                const std::vector<std::string>& fused = {}) {
  Json a = {{"padding", attr_s(padding)},
            {"strides", attr_ints({1, stride, stride, 1})},
            {"dilations", attr_ints({1, 1, 1, 1})},
            {"data_format", attr_s("NHWC")}};
  if (!fused.empty()) {
    a["fused_ops"] = attr_strs(fused);
    const bool prelu = std::find(fused.begin(), fused.end(), "Prelu") != fused.end();
    a["num_args"] = {{"i", prelu ? "2" : "1"}};  // bias, and the slopes for Prelu
  }
  return a;
}

torch::Tensor run_one(const GraphModel& m, const torch::Tensor& x, const std::string& out) {
  return m.run({{"x", x}}, {out}).at(out);
}

// Slow reference convolution by TensorFlow's definition, with the padding before the data
// given explicitly (worked out by hand for each case). Depthwise when `mult` > 0.
torch::Tensor reference_conv(const torch::Tensor& x, const torch::Tensor& f, int64_t stride,
                             int64_t pad_top, int64_t pad_left, int64_t out_h, int64_t out_w,
                             int64_t mult) {
  const int64_t kh = f.size(0), kw = f.size(1), cin = x.size(3);
  const int64_t cout = mult > 0 ? cin * mult : f.size(3);
  torch::Tensor y = torch::zeros({1, out_h, out_w, cout});
  auto xa = x.accessor<float, 4>();
  auto fa = f.accessor<float, 4>();
  auto ya = y.accessor<float, 4>();
  for (int64_t oy = 0; oy < out_h; ++oy) {
    for (int64_t ox = 0; ox < out_w; ++ox) {
      for (int64_t oc = 0; oc < cout; ++oc) {
        double sum = 0;
        for (int64_t ky = 0; ky < kh; ++ky) {
          for (int64_t kx = 0; kx < kw; ++kx) {
            const int64_t iy = oy * stride - pad_top + ky, ix = ox * stride - pad_left + kx;
            if (iy < 0 || ix < 0 || iy >= x.size(1) || ix >= x.size(2)) continue;
            if (mult > 0) {
              sum += xa[0][iy][ix][oc / mult] * fa[ky][kx][oc / mult][oc % mult];
            } else {
              for (int64_t ic = 0; ic < cin; ++ic) sum += xa[0][iy][ix][ic] * fa[ky][kx][ic][oc];
            }
          }
        }
        ya[0][oy][ox][oc] = static_cast<float>(sum);
      }
    }
  }
  return y;
}

TEST(TfjsLoader, DequantisesFloat16AndReadsInt32) {
  TinyModel t;
  t.placeholder("x", {1, 2, 2, 1});
  // 1.5, -2.25, 65504 (largest half), 2^-24 (smallest subnormal), -0.
  t.const_f16_bits("h", {0x3E00, 0xC080, 0x7BFF, 0x0001, 0x8000});
  t.const_i32("shape", {1, 4});
  t.op("flat", "Reshape", {"x", "shape"});
  auto m = GraphModel::load(t.write("f16"));
  torch::Tensor h = m->run({}, {"h"}).at("h");
  ASSERT_EQ(h.numel(), 5);
  EXPECT_EQ(h[0].item<float>(), 1.5f);
  EXPECT_EQ(h[1].item<float>(), -2.25f);
  EXPECT_EQ(h[2].item<float>(), 65504.0f);
  EXPECT_EQ(h[3].item<float>(), std::ldexp(1.0f, -24));
  EXPECT_TRUE(std::signbit(h[4].item<float>()));
  torch::Tensor flat = run_one(*m, torch::arange(4, torch::kFloat).reshape({1, 2, 2, 1}), "flat");
  EXPECT_EQ(flat.sizes(), (std::vector<int64_t>{1, 4}));
  EXPECT_EQ(flat[0][3].item<float>(), 3.0f);
  EXPECT_EQ(m->input_names(), std::vector<std::string>{"x"});
  EXPECT_EQ(m->op_of("flat"), "Reshape");
  EXPECT_EQ(m->output_names(), std::vector<std::string>{"flat"});  // the only sink
}

TEST(TfjsLoader, UnknownOpIsALoadErrorNamingOpAndNode) {
  TinyModel t;
  t.placeholder("x", {1, 2});
  t.op("weird_node", "FancyNewOp", {"x"});
  const fs::path file = t.write("unknown_op");
  try {
    GraphModel::load(file);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("FancyNewOp"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("weird_node"), std::string::npos) << e.what();
  }
}

TEST(TfjsLoader, MissingFilesAreNamed) {
  try {
    GraphModel::load("/nonexistent/dir/model.json");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kAssetMissing);
    EXPECT_NE(std::string(e.what()).find("/nonexistent/dir/model.json"), std::string::npos);
  }
  TinyModel t;
  t.placeholder("x", {1});
  t.const_i32("c", {1, 2, 3});
  const fs::path file = t.write("missing_bin");
  fs::remove(file.parent_path() / "weights.bin");
  try {
    GraphModel::load(file);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kAssetMissing);
    EXPECT_NE(std::string(e.what()).find("weights.bin"), std::string::npos) << e.what();
  }
  // A truncated weight file is an error too, not a read past the end.
  std::ofstream(file.parent_path() / "weights.bin", std::ios::binary) << "abcd";
  EXPECT_THROW(GraphModel::load(file), Error);
}

// TF 'SAME' with stride 2 and a 3x3 window: a 4-pixel side gives 2 outputs and pads 0 before,
// 1 after; a 5-pixel side gives 3 outputs and pads 1 before and after. torch's symmetric
// padding would get the even case wrong.
TEST(TfjsOps, SameConvStride2OnEvenAndOddSides) {
  torch::manual_seed(1);
  torch::Tensor filter = torch::randn({3, 3, 2, 3});
  torch::Tensor x = torch::randn({1, 4, 5, 2});  // height even, width odd
  TinyModel t;
  t.placeholder("x", {-1, -1, -1, 2});
  t.const_f32("w", filter);
  t.op("conv", "Conv2D", {"x", "w"}, conv_attrs("SAME", 2));
  auto m = GraphModel::load(t.write("same_conv"));
  torch::Tensor y = run_one(*m, x, "conv");
  torch::Tensor ref = reference_conv(x, filter, 2, /*pad_top=*/0, /*pad_left=*/1, 2, 3, 0);
  ASSERT_EQ(y.sizes(), ref.sizes());
  EXPECT_TRUE(torch::allclose(y, ref, 1e-5, 1e-5)) << y - ref;

  // The transposed case (odd height, even width) through the same model.
  torch::Tensor x2 = torch::randn({1, 5, 4, 2});
  torch::Tensor y2 = run_one(*m, x2, "conv:0");
  torch::Tensor ref2 = reference_conv(x2, filter, 2, 1, 0, 3, 2, 0);
  EXPECT_TRUE(torch::allclose(y2, ref2, 1e-5, 1e-5));
}

TEST(TfjsOps, FusedConvBiasRelu) {
  TinyModel t;
  t.placeholder("x", {1, 1, 2, 1});
  t.const_f32("w", torch::tensor({2.0f, -1.0f}).reshape({1, 1, 1, 2}));
  t.const_f32("b", torch::tensor({0.5f, 0.25f}));
  t.op("conv", "_FusedConv2D", {"x", "w", "b"}, conv_attrs("VALID", 1, {"BiasAdd", "Relu"}));
  auto m = GraphModel::load(t.write("fused_conv"));
  torch::Tensor y = run_one(*m, torch::tensor({1.0f, -3.0f}).reshape({1, 1, 2, 1}), "conv");
  // pixel 1: (2*1+0.5, -1*1+0.25) -> (2.5, 0); pixel 2: (-6+0.5, 3+0.25) -> (0, 3.25)
  torch::Tensor expected = torch::tensor({2.5f, 0.0f, 0.0f, 3.25f}).reshape({1, 1, 2, 2});
  EXPECT_TRUE(torch::equal(y, expected)) << y;
}

TEST(TfjsOps, DepthwiseConvWithMultiplierAndStride) {
  torch::manual_seed(2);
  torch::Tensor filter = torch::randn({3, 3, 3, 2});  // 3 channels, multiplier 2
  torch::Tensor x = torch::randn({1, 5, 6, 3});
  TinyModel t;
  t.placeholder("x", {1, 5, 6, 3});
  t.const_f32("w", filter);
  t.op("dw", "DepthwiseConv2dNative", {"x", "w"}, conv_attrs("SAME", 2));
  auto m = GraphModel::load(t.write("depthwise"));
  torch::Tensor y = run_one(*m, x, "dw");
  // height 5 -> 3 outputs, pad 1 before; width 6 -> 3 outputs, total pad 1: 0 before.
  torch::Tensor ref = reference_conv(x, filter, 2, 1, 0, 3, 3, 2);
  ASSERT_EQ(y.sizes(), ref.sizes());
  EXPECT_TRUE(torch::allclose(y, ref, 1e-5, 1e-5));
}

TEST(TfjsOps, SameMaxPoolIgnoresPadding) {
  // 3x3 window, stride 2 on a 1x4 row of negative values: outputs 2, padding 0 before and 1
  // after; padded cells must not win (a zero pad would).
  TinyModel t;
  t.placeholder("x", {1, 1, 4, 1});
  t.op("pool", "MaxPool", {"x"},
       {{"padding", attr_s("SAME")},
        {"strides", attr_ints({1, 2, 2, 1})},
        {"ksize", attr_ints({1, 3, 3, 1})},
        {"data_format", attr_s("NHWC")}});
  auto m = GraphModel::load(t.write("maxpool"));
  torch::Tensor y =
      run_one(*m, torch::tensor({-5.0f, -4.0f, -3.0f, -2.0f}).reshape({1, 1, 4, 1}), "pool");
  // windows: columns 0..2 -> -3; columns 2..3 (+pad) -> -2
  EXPECT_TRUE(torch::equal(y.flatten(), torch::tensor({-3.0f, -2.0f}))) << y;
}

TEST(TfjsOps, PreluPerChannel) {
  TinyModel t;
  t.placeholder("x", {1, 1, 2, 2});
  t.const_f32("alpha", torch::tensor({0.1f, 2.0f}));
  t.op("p", "Prelu", {"x", "alpha"});
  auto m = GraphModel::load(t.write("prelu"));
  torch::Tensor y =
      run_one(*m, torch::tensor({-1.0f, -1.0f, 3.0f, -0.5f}).reshape({1, 1, 2, 2}), "p");
  torch::Tensor expected = torch::tensor({-0.1f, -2.0f, 3.0f, -1.0f}).reshape({1, 1, 2, 2});
  EXPECT_TRUE(torch::allclose(y, expected)) << y;
}

TEST(TfjsOps, MeanKeepDims) {
  TinyModel t;
  t.placeholder("x", {1, 2, 2, 2});
  t.const_i32("axes", {1, 2});
  t.op("keep", "Mean", {"x", "axes"}, {{"keep_dims", {{"b", true}}}});
  t.op("drop", "Mean", {"x", "axes"}, {{"keep_dims", {{"b", false}}}});
  auto m = GraphModel::load(t.write("mean"));
  // channel 0: 0, 2, 4, 6 -> 3; channel 1: 1, 3, 5, 7 -> 4
  torch::Tensor x = torch::arange(8, torch::kFloat).reshape({1, 2, 2, 2});
  auto out = m->run({{"x", x}}, {"keep", "drop"});
  EXPECT_EQ(out["keep"].sizes(), (std::vector<int64_t>{1, 1, 1, 2}));
  EXPECT_EQ(out["drop"].sizes(), (std::vector<int64_t>{1, 2}));
  EXPECT_TRUE(torch::equal(out["drop"].flatten(), torch::tensor({3.0f, 4.0f})));
  EXPECT_TRUE(torch::equal(out["keep"].flatten(), torch::tensor({3.0f, 4.0f})));
}

TEST(TfjsOps, ResizeBilinearLegacyCoordinates) {
  // TF's default (no half-pixel centres): source = dest * in / out, clamped at the edge.
  TinyModel t;
  t.placeholder("x", {1, 1, 2, 1});
  t.const_i32("size", {1, 4});
  t.op("r", "ResizeBilinear", {"x", "size"},
       {{"align_corners", {{"b", false}}}, {"half_pixel_centers", {{"b", false}}}});
  auto m = GraphModel::load(t.write("resize"));
  torch::Tensor y = run_one(*m, torch::tensor({0.0f, 1.0f}).reshape({1, 1, 2, 1}), "r");
  EXPECT_TRUE(torch::allclose(y.flatten(), torch::tensor({0.0f, 0.5f, 1.0f, 1.0f}))) << y;
}

TEST(TfjsOps, SameAvgPoolDividesByTheCellsInside) {
  // 3x3 window, stride 2 on a 1x4 row: 1 padded row above and below, the second window one
  // padded column on the right; TF averages the cells inside the image only.
  TinyModel t;
  t.placeholder("x", {1, 1, 4, 1});
  t.op("pool", "AvgPool", {"x"},
       {{"padding", attr_s("SAME")},
        {"strides", attr_ints({1, 2, 2, 1})},
        {"ksize", attr_ints({1, 3, 3, 1})},
        {"data_format", attr_s("NHWC")}});
  auto m = GraphModel::load(t.write("avgpool"));
  torch::Tensor y =
      run_one(*m, torch::tensor({1.0f, 2.0f, 3.0f, 4.0f}).reshape({1, 1, 4, 1}), "pool");
  // windows: columns 0..2 -> (1 + 2 + 3) / 3; columns 2..3 -> (3 + 4) / 2
  EXPECT_TRUE(torch::allclose(y.flatten(), torch::tensor({2.0f, 3.5f}))) << y;
}

TEST(TfjsOps, ResizeBilinearHalfPixelAndAlignCornersToASizeComputedInTheGraph) {
  // The size is twice the input's height and width, from its Shape (as RVM's decoder does).
  TinyModel t;
  t.placeholder("x", {1, -1, -1, 1});
  t.const_i32("begin", {1});
  t.const_i32("end", {3});
  t.const_i32("step", {1});
  t.const_i32("two", {2});
  t.op("shape", "Shape", {"x"});
  t.op("hw", "StridedSlice", {"shape", "begin", "end", "step"});
  t.op("size", "Mul", {"hw", "two"});
  t.op("half", "ResizeBilinear", {"x", "size"},
       {{"align_corners", {{"b", false}}}, {"half_pixel_centers", {{"b", true}}}});
  t.op("corners", "ResizeBilinear", {"x", "size"},
       {{"align_corners", {{"b", true}}}, {"half_pixel_centers", {{"b", false}}}});
  auto m = GraphModel::load(t.write("resize_runtime"));
  auto out =
      m->run({{"x", torch::tensor({0.0f, 1.0f}).reshape({1, 1, 2, 1})}}, {"half", "corners"});
  ASSERT_EQ(out["half"].sizes(), (std::vector<int64_t>{1, 2, 4, 1}));
  // Half-pixel: source = (dest + 0.5) / 2 - 0.5 = -0.25, 0.25, 0.75, 1.25, clamped at the edges.
  EXPECT_TRUE(
      torch::allclose(out["half"][0][1].flatten(), torch::tensor({0.0f, 0.25f, 0.75f, 1.0f})))
      << out["half"];
  // Align-corners: source = dest * (2 - 1) / (4 - 1).
  EXPECT_TRUE(torch::allclose(out["corners"][0][0].flatten(),
                              torch::tensor({0.0f, 1.0f / 3, 2.0f / 3, 1.0f})))
      << out["corners"];
}

TEST(TfjsOps, AtrousDepthwiseConvThroughSpaceToBatch) {
  // How the converter writes a 3x3 depthwise convolution with dilation 2 and SAME padding on a
  // 5 x 6 input: pad 2 on each side (plus one row, to a multiple of the block), move the 2 x 2
  // block offsets into the batch, convolve VALID, move them back and crop the extra row.
  torch::manual_seed(4);
  const torch::Tensor x = torch::randn({1, 5, 6, 2});
  const torch::Tensor filter = torch::randn({3, 3, 2, 1});
  TinyModel t;
  t.placeholder("x", {1, 5, 6, 2});
  t.const_f32("w", filter);
  t.const_i32("block", {2, 2});
  t.const_i32("pads", {2, 3, 2, 2});
  t.const_i32("crops", {0, 1, 0, 0});
  t.op("s2b", "SpaceToBatchND", {"x", "block", "pads"});
  t.op("dw", "DepthwiseConv2dNative", {"s2b", "w"}, conv_attrs("VALID", 1));
  t.op("b2s", "BatchToSpaceND", {"dw", "block", "crops"});
  auto m = GraphModel::load(t.write("atrous"));
  auto out = m->run({{"x", x}}, {"s2b", "b2s"});
  EXPECT_EQ(out["s2b"].sizes(), (std::vector<int64_t>{4, 5, 5, 2}));
  // Batch slice 1 is block offset (0, 1): padded rows 0, 2, ..., columns 1, 3, ...; padded
  // (2, 3) is x(0, 1).
  EXPECT_EQ(out["s2b"][1][1][1][0].item<float>(), x[0][0][1][0].item<float>());
  const torch::Tensor y = out["b2s"];
  ASSERT_EQ(y.sizes(), x.sizes());
  torch::Tensor ref = torch::zeros_like(x);
  auto xa = x.accessor<float, 4>();
  auto fa = filter.accessor<float, 4>();
  auto ra = ref.accessor<float, 4>();
  for (int64_t oy = 0; oy < 5; ++oy) {
    for (int64_t ox = 0; ox < 6; ++ox) {
      for (int64_t c = 0; c < 2; ++c) {
        for (int64_t ky = 0; ky < 3; ++ky) {
          for (int64_t kx = 0; kx < 3; ++kx) {
            const int64_t iy = oy + 2 * ky - 2, ix = ox + 2 * kx - 2;
            if (iy >= 0 && ix >= 0 && iy < 5 && ix < 6)
              ra[0][oy][ox][c] += xa[0][iy][ix][c] * fa[ky][kx][c][0];
          }
        }
      }
    }
  }
  EXPECT_TRUE(torch::allclose(y, ref, 1e-5, 1e-5)) << y - ref;
}

TEST(TfjsOps, DepthwiseConvWithAFilterComputedInTheGraph) {
  // RVM passes its box filter into a tf.cond branch: the filter is not a constant there.
  torch::manual_seed(5);
  const torch::Tensor filter = torch::randn({3, 3, 3, 1});
  const torch::Tensor x = torch::randn({1, 4, 5, 3});
  TinyModel t;
  t.placeholder("x", {1, 4, 5, 3});
  t.placeholder("f", {3, 3, 3, 1});
  t.op("passed", "Identity", {"f"});
  t.op("dw", "DepthwiseConv2dNative", {"x", "passed"}, conv_attrs("SAME", 1));
  auto m = GraphModel::load(t.write("runtime_filter"));
  const torch::Tensor y = m->run({{"x", x}, {"f", filter}}, {"dw"}).at("dw");
  const torch::Tensor ref = reference_conv(x, filter, 1, 1, 1, 4, 5, 1);
  EXPECT_TRUE(torch::allclose(y, ref, 1e-5, 1e-5)) << y - ref;
}

TEST(TfjsOps, SplitSplitVSliceAndBroadcastTo) {
  TinyModel t;
  t.placeholder("x", {1, 2, 2, 4});
  t.const_i32("axis", {3});
  t.const_i32("sizes", {1, -1});
  t.const_i32("begin", {0, 1, 0, 1});
  t.const_i32("extent", {-1, 1, 2, 2});
  t.const_f32("row", torch::tensor({1.0f, 2.0f, 3.0f, 4.0f}).reshape({1, 1, 1, 4}));
  t.op("split", "Split", {"axis", "x"}, {{"num_split", {{"i", "2"}}}});
  t.op("splitv", "SplitV", {"x", "sizes", "axis"}, {{"num_split", {{"i", "2"}}}});
  t.op("slice", "Slice", {"x", "begin", "extent"});
  t.op("shape", "Shape", {"x"});
  t.op("wide", "BroadcastTo", {"row", "shape"});
  auto m = GraphModel::load(t.write("split"));
  const torch::Tensor x = torch::arange(16, torch::kFloat).reshape({1, 2, 2, 4});
  auto out = m->run({{"x", x}}, {"split:0", "split:1", "splitv:0", "splitv:1", "slice", "wide"});
  using torch::indexing::Slice;
  EXPECT_TRUE(torch::equal(out["split:0"], x.index({Slice(), Slice(), Slice(), Slice(0, 2)})));
  EXPECT_TRUE(torch::equal(out["split:1"], x.index({Slice(), Slice(), Slice(), Slice(2, 4)})));
  EXPECT_TRUE(torch::equal(out["splitv:0"], x.index({Slice(), Slice(), Slice(), Slice(0, 1)})));
  EXPECT_TRUE(torch::equal(out["splitv:1"], x.index({Slice(), Slice(), Slice(), Slice(1, 4)})));
  EXPECT_TRUE(
      torch::equal(out["slice"], x.index({Slice(), Slice(1, 2), Slice(0, 2), Slice(1, 3)})));
  ASSERT_EQ(out["wide"].sizes(), x.sizes());
  EXPECT_EQ(out["wide"][0][1][0][2].item<float>(), 3.0f);
}

TEST(TfjsRun, SwitchAndMergeRunOnlyTheBranchTaken) {
  // tf.cond(ratio == 1, lambda: x, lambda: x * 2) as the converter writes it, with a node on
  // the false branch that fails whenever it runs.
  TinyModel t;
  t.placeholder("x", {1, 2});
  t.placeholder("ratio", {});
  t.const_f32("one", torch::tensor(1.0f));
  t.const_f32("two", torch::tensor(2.0f));
  t.const_i32("bad_shape", {3, 5});
  t.op("pred", "Equal", {"ratio", "one"});
  t.op("switch", "Switch", {"x", "pred"});
  t.op("then", "Identity", {"switch:1"});
  t.op("else", "Mul", {"switch:0", "two"});
  t.op("trap", "Reshape", {"switch:0", "bad_shape"});
  t.op("merged", "Merge", {"then", "else"});
  t.op("trapped", "Merge", {"then", "trap"});
  auto m = GraphModel::load(t.write("cond"));
  const torch::Tensor x = torch::tensor({1.0f, -3.0f}).reshape({1, 2});
  auto taken =
      m->run({{"x", x}, {"ratio", torch::tensor(1.0f)}}, {"merged", "merged:1", "trapped"});
  EXPECT_TRUE(torch::equal(taken["merged"], x));
  EXPECT_EQ(taken["merged:1"].item<int>(), 0);
  EXPECT_TRUE(torch::equal(taken["trapped"], x));
  EXPECT_THROW(m->run({{"x", x}, {"ratio", torch::tensor(1.0f)}}, {"else"}), Error);  // not taken
  auto other = m->run({{"x", x}, {"ratio", torch::tensor(0.5f)}}, {"merged", "merged:1"});
  EXPECT_TRUE(torch::equal(other["merged"], x * 2));
  EXPECT_EQ(other["merged:1"].item<int>(), 1);
  EXPECT_THROW(m->run({{"x", x}, {"ratio", torch::tensor(0.5f)}}, {"trapped"}), Error);
}

TEST(TfjsRun, GradientsFlowToTheInput) {
  TinyModel t;
  t.placeholder("x", {1, 2, 2, 2});
  t.const_f32("w", torch::tensor({1.0f, 2.0f, 3.0f, 4.0f}).reshape({1, 1, 2, 2}));
  t.const_f32("b", torch::tensor({0.0f, 0.0f}));
  t.op("conv", "_FusedConv2D", {"x", "w", "b"}, conv_attrs("SAME", 1, {"BiasAdd", "Relu"}));
  auto m = GraphModel::load(t.write("grad"));
  torch::Tensor x = torch::ones({1, 2, 2, 2}).requires_grad_(true);
  run_one(*m, x, "conv").sum().backward();
  ASSERT_TRUE(x.grad().defined());
  // All outputs positive, so d(sum)/dx[c] = sum over output channels of w[c][oc].
  torch::Tensor expected = torch::tensor({3.0f, 7.0f}).repeat({1, 2, 2, 1});
  EXPECT_TRUE(torch::allclose(x.grad(), expected)) << x.grad();
}

TEST(TfjsRun, RunsOnlyTheNeededNodesAndNamesAFailingNode) {
  TinyModel t;
  t.placeholder("x", {1, 2, 2, 1});
  t.const_i32("bad_shape", {3, 5});
  t.op("bad", "Reshape", {"x", "bad_shape"});  // 4 values cannot become 3x5
  t.op("good", "Sigmoid", {"x"});
  auto m = GraphModel::load(t.write("needed"));
  torch::Tensor x = torch::zeros({1, 2, 2, 1});
  EXPECT_TRUE(torch::allclose(run_one(*m, x, "good"), torch::full({1, 2, 2, 1}, 0.5f)));
  try {
    run_one(*m, x, "bad");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'bad'"), std::string::npos) << e.what();
  }
  EXPECT_THROW(run_one(*m, x, "no_such_node"), Error);
  EXPECT_THROW(run_one(*m, torch::zeros({1, 3, 2, 1}), "good"), Error);  // wrong input shape
  EXPECT_THROW(m->run({}, {"good"}), Error);                             // missing input
}

TEST(TfjsRun, ConcurrentRunsAgree) {
  torch::manual_seed(3);
  TinyModel t;
  t.placeholder("x", {1, 6, 6, 3});
  t.const_f32("w", torch::randn({3, 3, 3, 4}));
  t.op("conv", "Conv2D", {"x", "w"}, conv_attrs("SAME", 2));
  auto m = GraphModel::load(t.write("threads"));
  torch::Tensor x = torch::randn({1, 6, 6, 3});
  torch::NoGradGuard no_grad;
  const torch::Tensor expected = run_one(*m, x, "conv");
  std::vector<torch::Tensor> got(4);
  std::vector<std::thread> workers;
  for (size_t i = 0; i < got.size(); ++i) {
    workers.emplace_back([&, i] {
      for (int k = 0; k < 20; ++k) got[i] = run_one(*m, x, "conv");
    });
  }
  for (std::thread& w : workers) w.join();
  for (const torch::Tensor& g : got) EXPECT_TRUE(torch::equal(g, expected));
}

}  // namespace
}  // namespace p3d::tfjs
