#include "pipeline/tfjs/graph_model.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <limits>
#include <optional>
#include <set>
#include <sstream>

#include <spdlog/spdlog.h>
#include <nlohmann/json.hpp>

#include "pipeline/tfjs/tf_conventions.h"
#include "proto/error.h"

namespace p3d::tfjs {

using Tensors = std::vector<torch::Tensor>;
using Json = nlohmann::json;

struct InputRef {
  int node = 0;
  int slot = 0;
};

struct Node {
  std::string name;
  std::string op;
  std::vector<InputRef> inputs;  // data inputs; control dependencies ("^x") are dropped
  Tensors constant;              // Const nodes and nodes folded at load time
  std::function<Tensors(const Tensors&)> fn;  // runtime executor; empty for constants
  std::vector<int64_t> placeholder_shape;     // -1 = any size
};

namespace {

std::string base64_decode(const std::string& in) {
  std::string out;
  int value = 0;
  int bits = -8;
  for (unsigned char c : in) {
    int d;
    if (c >= 'A' && c <= 'Z') {
      d = c - 'A';
    } else if (c >= 'a' && c <= 'z') {
      d = c - 'a' + 26;
    } else if (c >= '0' && c <= '9') {
      d = c - '0' + 52;
    } else if (c == '+' || c == '-') {
      d = 62;
    } else if (c == '/' || c == '_') {
      d = 63;
    } else {
      break;  // '=' padding ends the data
    }
    value = (value << 6) | d;
    bits += 6;
    if (bits >= 0) {
      out.push_back(static_cast<char>((value >> bits) & 0xff));
      bits -= 8;
    }
  }
  return out;
}

// Attributes of one node, as the TF.js converter writes them (protobuf JSON mapping).
class Attrs {
 public:
  explicit Attrs(const Json& attr) : attr_(attr) {}
  bool has(const char* key) const { return attr_.is_object() && attr_.contains(key); }
  std::string str(const char* key, const std::string& fallback = "") const {
    if (!has(key) || !attr_[key].contains("s")) return fallback;
    return base64_decode(attr_[key]["s"].get<std::string>());
  }
  int64_t integer(const char* key, int64_t fallback = 0) const {
    if (!has(key) || !attr_[key].contains("i")) return fallback;
    return to_int(attr_[key]["i"]);
  }
  double real(const char* key, double fallback = 0) const {
    if (!has(key) || !attr_[key].contains("f")) return fallback;
    return attr_[key]["f"].get<double>();
  }
  bool boolean(const char* key, bool fallback = false) const {
    if (!has(key) || !attr_[key].contains("b")) return fallback;
    return attr_[key]["b"].get<bool>();
  }
  std::vector<int64_t> ints(const char* key) const {
    std::vector<int64_t> out;
    if (has(key) && attr_[key].contains("list") && attr_[key]["list"].contains("i")) {
      for (const Json& v : attr_[key]["list"]["i"]) out.push_back(to_int(v));
    }
    return out;
  }
  std::vector<std::string> strs(const char* key) const {
    std::vector<std::string> out;
    if (has(key) && attr_[key].contains("list") && attr_[key]["list"].contains("s")) {
      for (const Json& v : attr_[key]["list"]["s"])
        out.push_back(base64_decode(v.get<std::string>()));
    }
    return out;
  }
  std::string type(const char* key) const {
    if (!has(key) || !attr_[key].contains("type")) return "";
    return attr_[key]["type"].get<std::string>();
  }

 private:
  // int64 values are strings in the protobuf JSON mapping; accept numbers too.
  static int64_t to_int(const Json& v) {
    return v.is_string() ? std::stoll(v.get<std::string>()) : v.get<int64_t>();
  }
  const Json& attr_;
};

std::vector<int64_t> int_values(const torch::Tensor& t) {
  torch::Tensor c = t.to(torch::kLong).contiguous().flatten();
  return std::vector<int64_t>(c.data_ptr<int64_t>(), c.data_ptr<int64_t>() + c.numel());
}

int64_t normalize_axis(int64_t axis, int64_t rank) {
  return axis < 0 ? axis + rank : axis;
}

// ---- Convolution and pooling geometry (TensorFlow's rules) ----

struct Window {
  int64_t kh = 1, kw = 1, sh = 1, sw = 1, dh = 1, dw = 1;
  std::string padding;               // SAME, VALID or EXPLICIT
  std::vector<int64_t> explicit_hw;  // top, bottom, left, right for EXPLICIT
};

struct Pads {
  int64_t top = 0, bottom = 0, left = 0, right = 0;
  bool symmetric() const { return top == bottom && left == right; }
};

Pads window_pads(const Window& w, int64_t h, int64_t wd) {
  Pads p;
  if (w.padding == "SAME") {
    same_pad(h, w.kh, w.sh, w.dh, p.top, p.bottom);
    same_pad(wd, w.kw, w.sw, w.dw, p.left, p.right);
  } else if (w.padding == "EXPLICIT") {
    p = {w.explicit_hw[0], w.explicit_hw[1], w.explicit_hw[2], w.explicit_hw[3]};
  }
  return p;
}

Window read_window(const Attrs& a, const std::string& where, int64_t kh, int64_t kw) {
  if (a.str("data_format", "NHWC") != "NHWC") {
    throw Error(ErrorCode::kInvalidArgument,
                "tfjs model: data_format '" + a.str("data_format") + "' unsupported " + where);
  }
  Window w;
  w.kh = kh;
  w.kw = kw;
  std::vector<int64_t> s = a.ints("strides");
  if (s.size() == 4) {
    w.sh = s[1];
    w.sw = s[2];
  }
  std::vector<int64_t> d = a.ints("dilations");
  if (d.size() == 4) {
    w.dh = d[1];
    w.dw = d[2];
  }
  w.padding = a.str("padding", "VALID");
  if (w.padding == "EXPLICIT") {
    std::vector<int64_t> e = a.ints("explicit_paddings");
    if (e.size() != 8) fail_model("EXPLICIT padding needs 8 explicit_paddings " + where);
    w.explicit_hw = {e[2], e[3], e[4], e[5]};
  } else if (w.padding != "SAME" && w.padding != "VALID") {
    throw Error(ErrorCode::kInvalidArgument,
                "tfjs model: padding '" + w.padding + "' unsupported " + where);
  }
  return w;
}

// Pads an NHWC tensor on H and W (asymmetric padding that torch's conv cannot express).
torch::Tensor pad_hw(const torch::Tensor& x, const Pads& p, double value) {
  return torch::constant_pad_nd(x, {0, 0, p.left, p.right, p.top, p.bottom}, value);
}

// ---- Activations fused into convolutions and matmuls ----

struct Activation {
  enum Kind { kNone, kRelu, kRelu6, kPrelu, kLeakyRelu, kElu, kSigmoid, kTanh } kind = kNone;
  torch::Tensor alpha;  // Prelu: the slopes, one per channel (or one)
  double leaky = 0.2;
};

Activation::Kind activation_kind(const std::string& name) {
  if (name == "Relu") return Activation::kRelu;
  if (name == "Relu6") return Activation::kRelu6;
  if (name == "Prelu") return Activation::kPrelu;
  if (name == "LeakyRelu") return Activation::kLeakyRelu;
  if (name == "Elu") return Activation::kElu;
  if (name == "Sigmoid") return Activation::kSigmoid;
  if (name == "Tanh") return Activation::kTanh;
  return Activation::kNone;
}

// TF's Prelu, max(x, 0) + alpha * min(x, 0), with one slope per channel of the last dimension
// (or one for all). torch's prelu kernel wants channels on dim 1, which a [pixels, C] view of a
// channels-last tensor gives without a copy; it is far faster than a where() expression.
torch::Tensor prelu_last_dim(const torch::Tensor& x, const torch::Tensor& alpha) {
  const int64_t c = x.size(-1);
  if (alpha.numel() != c && alpha.numel() != 1) return torch::where(x > 0, x, x * alpha);
  return torch::prelu(x.reshape({-1, c}), alpha.flatten()).view(x.sizes());
}

// y has channels on the last dim (NHWC or [N, C]). In-place when no gradient is recorded for y.
torch::Tensor activate(torch::Tensor y, const Activation& act) {
  const bool inplace = !y.requires_grad();
  switch (act.kind) {
    case Activation::kNone:
      return y;
    case Activation::kRelu:
      return inplace ? y.relu_() : y.relu();
    case Activation::kRelu6:
      return inplace ? y.clamp_(0, 6) : y.clamp(0, 6);
    case Activation::kPrelu:
      return prelu_last_dim(y, act.alpha);
    case Activation::kLeakyRelu:
      return inplace ? torch::leaky_relu_(y, act.leaky) : torch::leaky_relu(y, act.leaky);
    case Activation::kElu:
      return torch::elu(y);
    case Activation::kSigmoid:
      return inplace ? y.sigmoid_() : y.sigmoid();
    case Activation::kTanh:
      return inplace ? y.tanh_() : y.tanh();
  }
  return y;
}

// ---- Graph construction ----

class Builder;
using OpFactory = std::function<std::function<Tensors(const Tensors&)>(Builder&)>;

// Context for building one node's executor: its attributes and constant inputs.
class Builder {
 public:
  Builder(const Node& node, const Json& json, const std::vector<std::unique_ptr<Node>>& nodes)
      : node_(node), attrs_(json.contains("attr") ? json["attr"] : empty_), nodes_(nodes) {}

  const Attrs& attrs() const { return attrs_; }
  std::string where() const { return "at node '" + node_.name + "' (" + node_.op + ")"; }
  size_t num_inputs() const { return node_.inputs.size(); }
  void need_inputs(size_t n) const {
    if (node_.inputs.size() < n) {
      fail_model("expected " + std::to_string(n) + " inputs " + where());
    }
  }
  // The value of input i when it is a constant (possibly folded), else nullopt.
  std::optional<torch::Tensor> constant(size_t i) const {
    need_inputs(i + 1);
    const InputRef& ref = node_.inputs[i];
    const Node& src = *nodes_[ref.node];
    if (src.constant.empty()) return std::nullopt;
    if (ref.slot >= static_cast<int>(src.constant.size())) {
      fail_model("input slot out of range " + where());
    }
    return src.constant[ref.slot];
  }
  torch::Tensor require_constant(size_t i, const char* what) const {
    std::optional<torch::Tensor> c = constant(i);
    if (!c) {
      throw Error(ErrorCode::kInvalidArgument,
                  std::string("tfjs model: ") + what + " must be a constant " + where());
    }
    return *c;
  }

 private:
  static inline const Json empty_ = Json::object();
  const Node& node_;
  Attrs attrs_;
  const std::vector<std::unique_ptr<Node>>& nodes_;
};

using Exec = std::function<Tensors(const Tensors&)>;

Exec unary(torch::Tensor (*f)(const torch::Tensor&)) {
  return [f](const Tensors& in) { return Tensors{f(in[0])}; };
}

Exec binary(torch::Tensor (*f)(const torch::Tensor&, const torch::Tensor&)) {
  return [f](const Tensors& in) { return Tensors{f(in[0], in[1])}; };
}

// Maximum (or Minimum) of a tensor and a scalar constant is a clamp: the same values, and a
// backward pass that is one mask instead of minimum's and maximum's tie-splitting gradients
// (ReLU6 as clip_by_value in faceres was a tenth of its backward time).
Exec clamp_or_binary(Builder& b, bool maximum) {
  b.need_inputs(2);
  if (const std::optional<torch::Tensor> c = b.constant(1); c && c->numel() == 1) {
    const double v = c->to(torch::kDouble).item<double>();
    if (maximum) return [v](const Tensors& in) { return Tensors{in[0].clamp_min(v)}; };
    return [v](const Tensors& in) { return Tensors{in[0].clamp_max(v)}; };
  }
  return binary(maximum ? torch::maximum : torch::minimum);
}

// A TF filter in torch's layout: HWIO -> OIHW, or for depthwise [kh, kw, in, mult] ->
// [in * mult, 1, kh, kw] (output channel c * mult + m as in TF); channels-last, as the NHWC
// input is viewed.
torch::Tensor torch_filter(const torch::Tensor& filter, bool depthwise) {
  const torch::Tensor w =
      depthwise ? filter.permute({2, 3, 0, 1}).reshape({-1, 1, filter.size(0), filter.size(1)})
                : filter.permute({3, 2, 0, 1});
  return w.contiguous(torch::MemoryFormat::ChannelsLast);
}

// Conv2D, _FusedConv2D, DepthwiseConv2dNative and FusedDepthwiseConv2dNative. A constant filter
// (and bias, Prelu slopes) is converted once to torch's layout; a filter computed in the graph
// (a variable passed into a tf.cond branch) is converted on each run. The NHWC input is viewed
// as a channels-last NCHW tensor, so no copy happens on the way in or out.
Exec make_conv(Builder& b, bool depthwise, bool fused) {
  b.need_inputs(2);
  const std::optional<torch::Tensor> constant_filter = b.constant(1);
  torch::Tensor weight;  // undefined = read from the input on each run
  if (constant_filter) {
    const torch::Tensor filter = constant_filter->to(torch::kFloat);
    if (filter.dim() != 4) fail_model("filter must be 4-D " + b.where());
    weight = torch_filter(filter, depthwise);
  }
  const Attrs& a = b.attrs();
  // The kernel size is set per run from the filter; read_window only checks the attributes.
  const Window window = read_window(a, b.where(), 1, 1);
  torch::Tensor bias;  // undefined = none
  Activation act;
  if (fused) {
    if (!weight.defined()) fail_model("a fused convolution needs a constant filter " + b.where());
    const int64_t out_channels = weight.size(0);
    std::vector<std::string> ops = a.strs("fused_ops");
    size_t arg = 2;
    for (size_t k = 0; k < ops.size(); ++k) {
      if (k == 0 && ops[k] == "BiasAdd") {
        bias = b.require_constant(arg++, "the bias").to(torch::kFloat).flatten().contiguous();
        if (bias.numel() != out_channels) fail_model("bias size mismatch " + b.where());
        continue;
      }
      Activation::Kind kind = activation_kind(ops[k]);
      if (kind == Activation::kNone || k + 1 != ops.size() || act.kind != Activation::kNone) {
        throw Error(ErrorCode::kInvalidArgument,
                    "tfjs model: unsupported fused op '" + ops[k] + "' " + b.where());
      }
      act.kind = kind;
      if (kind == Activation::kPrelu) {
        act.alpha = b.require_constant(arg++, "the Prelu alpha").to(torch::kFloat).flatten();
        if (act.alpha.numel() != 1 && act.alpha.numel() != out_channels) {
          fail_model("Prelu alpha size mismatch " + b.where());
        }
      } else if (kind == Activation::kLeakyRelu) {
        act.leaky = a.real("leakyrelu_alpha", 0.2);
      }
    }
  }
  return [window, weight, bias, act, depthwise](const Tensors& in) {
    torch::Tensor x = in[0];
    if (x.dim() != 4) {
      throw Error(ErrorCode::kInvalidArgument, "convolution input must be 4-D NHWC");
    }
    torch::Tensor wt = weight;
    if (!wt.defined()) {
      if (in[1].dim() != 4) throw Error(ErrorCode::kInvalidArgument, "filter must be 4-D");
      wt = torch_filter(in[1].to(torch::kFloat), depthwise);
    }
    Window w = window;
    w.kh = wt.size(2);
    w.kw = wt.size(3);
    const int64_t groups = depthwise ? x.size(3) : 1;
    Pads p = window_pads(w, x.size(1), x.size(2));
    std::vector<int64_t> padding{p.top, p.left};
    if (!p.symmetric()) {
      x = pad_hw(x, p, 0.0);
      padding = {0, 0};
    }
    torch::Tensor y = torch::conv2d(x.permute({0, 3, 1, 2}), wt, bias, {w.sh, w.sw}, padding,
                                    {w.dh, w.dw}, groups);
    return Tensors{activate(y.permute({0, 2, 3, 1}), act)};
  };
}

// The window of MaxPool and AvgPool: ksize [1, h, w, 1], strides and padding.
Window pool_window(const Builder& b) {
  std::vector<int64_t> k = b.attrs().ints("ksize");
  if (k.size() != 4 || k[0] != 1 || k[3] != 1) fail_model("ksize must be [1,h,w,1] " + b.where());
  return read_window(b.attrs(), b.where(), k[1], k[2]);
}

Exec make_max_pool(Builder& b) {
  const Window w = pool_window(b);
  return [w](const Tensors& in) {
    torch::Tensor x = in[0];
    Pads p = window_pads(w, x.size(1), x.size(2));
    std::vector<int64_t> padding{p.top, p.left};
    // torch pads with -inf itself only for symmetric padding up to half the window.
    if (!p.symmetric() || p.top > w.kh / 2 || p.left > w.kw / 2) {
      x = pad_hw(x, p, -std::numeric_limits<double>::infinity());
      padding = {0, 0};
    }
    torch::Tensor y =
        torch::max_pool2d(x.permute({0, 3, 1, 2}), {w.kh, w.kw}, {w.sh, w.sw}, padding);
    return Tensors{y.permute({0, 2, 3, 1})};
  };
}

// TF's average pool divides by the window's pixels inside the image, not by the window size.
Exec make_avg_pool(Builder& b) {
  const Window w = pool_window(b);
  return [w](const Tensors& in) {
    const torch::Tensor& x = in[0];
    const Pads p = window_pads(w, x.size(1), x.size(2));
    const auto pool = [&w](const torch::Tensor& nhwc) {
      return torch::avg_pool2d(nhwc.permute({0, 3, 1, 2}), {w.kh, w.kw}, {w.sh, w.sw})
          .permute({0, 2, 3, 1});
    };
    if (p.top + p.bottom + p.left + p.right == 0) return Tensors{pool(x)};
    const torch::Tensor inside = pool(pad_hw(torch::ones({1, x.size(1), x.size(2), 1}), p, 0.0));
    return Tensors{pool(pad_hw(x, p, 0.0)) / inside};
  };
}

Exec make_matmul(Builder& b) {
  b.need_inputs(2);
  const Attrs& a = b.attrs();
  const bool ta = a.boolean("transpose_a");
  torch::Tensor rhs = b.require_constant(1, "the weight matrix").to(torch::kFloat);
  if (rhs.dim() != 2) fail_model("MatMul weight must be 2-D " + b.where());
  if (a.boolean("transpose_b")) rhs = rhs.t();
  rhs = rhs.contiguous();
  torch::Tensor bias;  // undefined = none
  Activation act;
  size_t arg = 2;
  for (const std::string& op : a.strs("fused_ops")) {
    if (op == "BiasAdd" && !bias.defined() && act.kind == Activation::kNone) {
      bias = b.require_constant(arg++, "the bias").to(torch::kFloat).flatten().contiguous();
      continue;
    }
    Activation::Kind kind = activation_kind(op);
    if (kind == Activation::kNone || act.kind != Activation::kNone) {
      throw Error(ErrorCode::kInvalidArgument,
                  "tfjs model: unsupported fused op '" + op + "' " + b.where());
    }
    act.kind = kind;
    if (kind == Activation::kPrelu) {
      act.alpha = b.require_constant(arg++, "the Prelu alpha").to(torch::kFloat).flatten();
    } else if (kind == Activation::kLeakyRelu) {
      act.leaky = a.real("leakyrelu_alpha", 0.2);
    }
  }
  return [ta, rhs, bias, act](const Tensors& in) {
    torch::Tensor x = ta ? in[0].t() : in[0];
    torch::Tensor y = bias.defined() ? torch::addmm(bias, x, rhs) : torch::mm(x, rhs);
    return Tensors{activate(y, act)};
  };
}

// TensorFlow's legacy ResizeBilinear along one axis (src = dst * in / out, neighbours clamped
// to the edge), which torch has no mode for.
torch::Tensor resize_axis_legacy(const torch::Tensor& x, int64_t dim, int64_t out) {
  const int64_t in = x.size(dim);
  if (in == out) return x;
  const float scale = static_cast<float>(in) / out;
  std::vector<int64_t> lo(out), hi(out);
  std::vector<float> frac(out);
  for (int64_t j = 0; j < out; ++j) {
    const float src = j * scale;
    const float fl = std::floor(src);
    lo[j] = std::clamp<int64_t>(static_cast<int64_t>(fl), 0, in - 1);
    hi[j] = std::min<int64_t>(static_cast<int64_t>(fl) + 1, in - 1);
    frac[j] = src - fl;
  }
  std::vector<int64_t> shape(x.dim(), 1);
  shape[dim] = out;
  torch::Tensor w = torch::tensor(frac).reshape(shape);
  torch::Tensor a = x.index_select(dim, torch::tensor(lo));
  torch::Tensor c = x.index_select(dim, torch::tensor(hi));
  return a + (c - a) * w;
}

// The size is read once when constant; sizes computed from the input's shape (RVM scales by
// its downsample_ratio input) are read on each run.
Exec make_resize_bilinear(Builder& b) {
  b.need_inputs(2);
  std::vector<int64_t> fixed;
  if (const std::optional<torch::Tensor> size = b.constant(1)) {
    fixed = int_values(*size);
    if (fixed.size() != 2) fail_model("ResizeBilinear size must have 2 values " + b.where());
  }
  const bool align = b.attrs().boolean("align_corners");
  const bool half = b.attrs().boolean("half_pixel_centers");
  return [fixed, align, half](const Tensors& in) {
    const std::vector<int64_t> size = fixed.empty() ? int_values(in[1]) : fixed;
    if (size.size() != 2 || size[0] <= 0 || size[1] <= 0) {
      throw Error(ErrorCode::kInvalidArgument, "ResizeBilinear size must be 2 positive values");
    }
    const torch::Tensor x = in[0].to(torch::kFloat);
    if (align || half) {
      // TF's align-corners and half-pixel coordinates are torch's align_corners true and false
      // (both clamp the neighbours to the edge); its channels-last kernel is several times
      // faster than two gathers at RVM's full-resolution refiner.
      return Tensors{torch::upsample_bilinear2d(x.permute({0, 3, 1, 2}), {size[0], size[1]}, align)
                         .permute({0, 2, 3, 1})};
    }
    return Tensors{resize_axis_legacy(resize_axis_legacy(x, 1, size[0]), 2, size[1])};
  };
}

torch::Tensor strided_slice(const torch::Tensor& input, const std::vector<int64_t>& begin,
                            const std::vector<int64_t>& end, const std::vector<int64_t>& strides,
                            int64_t begin_mask, int64_t end_mask, int64_t ellipsis_mask,
                            int64_t new_axis_mask, int64_t shrink_mask) {
  torch::Tensor x = input;
  const int64_t n = static_cast<int64_t>(begin.size());
  int64_t explicit_dims = 0;
  for (int64_t i = 0; i < n; ++i) {
    if (!((ellipsis_mask >> i) & 1) && !((new_axis_mask >> i) & 1)) ++explicit_dims;
  }
  int64_t d = 0;
  for (int64_t i = 0; i < n; ++i) {
    if ((ellipsis_mask >> i) & 1) {
      d += input.dim() - explicit_dims;
      continue;
    }
    if ((new_axis_mask >> i) & 1) {
      x = x.unsqueeze(d++);
      continue;
    }
    const int64_t size = x.size(d);
    if ((shrink_mask >> i) & 1) {
      int64_t idx = begin[i] < 0 ? begin[i] + size : begin[i];
      if (idx < 0 || idx >= size)
        throw Error(ErrorCode::kInvalidArgument, "slice index out of range");
      x = x.select(d, idx);
      continue;
    }
    const int64_t s = strides[i];
    if (s == 0) throw Error(ErrorCode::kInvalidArgument, "StridedSlice stride 0");
    int64_t lo = begin[i], hi = end[i];
    if (s > 0) {
      lo = ((begin_mask >> i) & 1) ? 0 : std::clamp<int64_t>(lo < 0 ? lo + size : lo, 0, size);
      hi = ((end_mask >> i) & 1) ? size : std::clamp<int64_t>(hi < 0 ? hi + size : hi, 0, size);
      x = x.slice(d, lo, std::max(lo, hi), s);
    } else {
      lo = ((begin_mask >> i) & 1) ? size - 1
                                   : std::clamp<int64_t>(lo < 0 ? lo + size : lo, -1, size - 1);
      hi = ((end_mask >> i) & 1) ? -1 : std::clamp<int64_t>(hi < 0 ? hi + size : hi, -1, size - 1);
      std::vector<int64_t> idx;
      for (int64_t k = lo; k > hi; k += s) idx.push_back(k);
      x = x.index_select(d, torch::tensor(idx, torch::kLong));
    }
    ++d;
  }
  return x;
}

// SpaceToBatchND: the M spatial dimensions after the batch are zero-padded, then each block
// offset (row-major over the block) becomes a batch slice: out[(offset) * N + n] holds the
// pixels padded[n, i * block + offset]. An atrous convolution in TF is this, a plain
// convolution, and BatchToSpaceND.
torch::Tensor space_to_batch(const torch::Tensor& x, const std::vector<int64_t>& block,
                             const std::vector<int64_t>& pads) {
  const int64_t m = static_cast<int64_t>(block.size());
  if (pads.size() != block.size() * 2 || x.dim() < m + 1) {
    throw Error(ErrorCode::kInvalidArgument, "SpaceToBatchND: block and paddings do not match");
  }
  std::vector<int64_t> torch_pads;  // torch wants the last dimension first
  for (int64_t d = x.dim() - 1; d >= 1; --d) {
    torch_pads.push_back(d <= m ? pads[2 * (d - 1)] : 0);
    torch_pads.push_back(d <= m ? pads[2 * (d - 1) + 1] : 0);
  }
  const torch::Tensor padded = torch::constant_pad_nd(x, torch_pads, 0.0);
  std::vector<int64_t> split{padded.size(0)}, perm, out{padded.size(0)};
  for (int64_t d = 0; d < m; ++d) {
    if (block[d] <= 0 || padded.size(d + 1) % block[d] != 0) {
      throw Error(ErrorCode::kInvalidArgument, "SpaceToBatchND: padded size not divisible");
    }
    split.push_back(padded.size(d + 1) / block[d]);
    split.push_back(block[d]);
    perm.push_back(2 + 2 * d);
    out[0] *= block[d];
    out.push_back(padded.size(d + 1) / block[d]);
  }
  perm.push_back(0);
  for (int64_t d = 0; d < m; ++d) perm.push_back(1 + 2 * d);
  for (int64_t d = m + 1; d < x.dim(); ++d) {
    perm.push_back(static_cast<int64_t>(split.size()));
    split.push_back(padded.size(d));
    out.push_back(padded.size(d));
  }
  return padded.reshape(split).permute(perm).reshape(out);
}

// BatchToSpaceND, the inverse: batch slices back to block offsets, then `crops` cut from the
// start and end of each spatial dimension.
torch::Tensor batch_to_space(const torch::Tensor& x, const std::vector<int64_t>& block,
                             const std::vector<int64_t>& crops) {
  const int64_t m = static_cast<int64_t>(block.size());
  int64_t blocks = 1;
  for (int64_t b : block) blocks *= b;
  if (crops.size() != block.size() * 2 || x.dim() < m + 1 || blocks <= 0 ||
      x.size(0) % blocks != 0) {
    throw Error(ErrorCode::kInvalidArgument, "BatchToSpaceND: block and crops do not match");
  }
  std::vector<int64_t> split(block), perm{m}, out{x.size(0) / blocks};
  split.push_back(x.size(0) / blocks);
  for (int64_t d = 0; d < m; ++d) {
    split.push_back(x.size(d + 1));
    perm.push_back(m + 1 + d);
    perm.push_back(d);
    out.push_back(x.size(d + 1) * block[d]);
  }
  for (int64_t d = m + 1; d < x.dim(); ++d) {
    perm.push_back(static_cast<int64_t>(split.size()));
    split.push_back(x.size(d));
    out.push_back(x.size(d));
  }
  torch::Tensor y = x.reshape(split).permute(perm).reshape(out);
  for (int64_t d = 0; d < m; ++d) {
    const int64_t begin = crops[2 * d], end = y.size(d + 1) - crops[2 * d + 1];
    if (begin < 0 || end < begin) throw Error(ErrorCode::kInvalidArgument, "BatchToSpaceND crops");
    y = y.slice(d + 1, begin, end);
  }
  return y;
}

// Split and SplitV: `sizes` may hold one -1, the rest of the axis.
Tensors split_sizes(const torch::Tensor& x, int64_t axis, std::vector<int64_t> sizes) {
  axis = normalize_axis(axis, x.dim());
  int64_t known = 0, unknown = -1;
  for (size_t i = 0; i < sizes.size(); ++i) {
    if (sizes[i] < 0) {
      unknown = static_cast<int64_t>(i);
    } else {
      known += sizes[i];
    }
  }
  if (unknown >= 0) sizes[unknown] = x.size(axis) - known;
  return torch::split_with_sizes(x, sizes, axis);
}

const std::map<std::string, OpFactory>& op_table() {
  static const std::map<std::string, OpFactory> table = [] {
    std::map<std::string, OpFactory> t;
    t["Identity"] = [](Builder&) { return [](const Tensors& in) { return Tensors{in[0]}; }; };
    t["Conv2D"] = [](Builder& b) { return make_conv(b, false, false); };
    t["_FusedConv2D"] = [](Builder& b) { return make_conv(b, false, true); };
    t["DepthwiseConv2dNative"] = [](Builder& b) { return make_conv(b, true, false); };
    t["FusedDepthwiseConv2dNative"] = [](Builder& b) { return make_conv(b, true, true); };
    t["MaxPool"] = make_max_pool;
    t["AvgPool"] = make_avg_pool;
    t["MatMul"] = make_matmul;
    t["_FusedMatMul"] = make_matmul;
    t["ResizeBilinear"] = make_resize_bilinear;
    t["Add"] = [](Builder&) {
      return binary([](const torch::Tensor& a, const torch::Tensor& c) { return a + c; });
    };
    t["AddV2"] = t["Add"];
    t["BiasAdd"] = t["Add"];  // NHWC: the bias broadcasts over the last dimension
    t["Sub"] = [](Builder&) {
      return binary([](const torch::Tensor& a, const torch::Tensor& c) { return a - c; });
    };
    t["Mul"] = [](Builder&) {
      return binary([](const torch::Tensor& a, const torch::Tensor& c) { return a * c; });
    };
    t["RealDiv"] = [](Builder&) {
      return binary([](const torch::Tensor& a, const torch::Tensor& c) { return a / c; });
    };
    t["Div"] = t["RealDiv"];
    t["Minimum"] = [](Builder& b) { return clamp_or_binary(b, false); };
    t["Maximum"] = [](Builder& b) { return clamp_or_binary(b, true); };
    t["FloorDiv"] = [](Builder&) {
      return binary(
          [](const torch::Tensor& a, const torch::Tensor& c) { return torch::div(a, c, "floor"); });
    };
    t["FloorMod"] = [](Builder&) {
      return binary(
          [](const torch::Tensor& a, const torch::Tensor& c) { return torch::remainder(a, c); });
    };
    t["Equal"] = [](Builder&) {
      return binary([](const torch::Tensor& a, const torch::Tensor& c) { return torch::eq(a, c); });
    };
    t["Relu"] = [](Builder&) { return unary(torch::relu); };
    t["Relu6"] = [](Builder&) {
      return unary([](const torch::Tensor& x) { return x.clamp(0, 6); });
    };
    t["Sigmoid"] = [](Builder&) { return unary(torch::sigmoid); };
    t["Tanh"] = [](Builder&) { return unary(torch::tanh); };
    t["Exp"] = [](Builder&) { return unary(torch::exp); };
    t["Sqrt"] = [](Builder&) { return unary(torch::sqrt); };
    t["Rsqrt"] = [](Builder&) { return unary(torch::rsqrt); };
    t["Square"] = [](Builder&) { return unary(torch::square); };
    t["Neg"] = [](Builder&) { return unary(torch::neg); };
    t["Softmax"] = [](Builder&) {
      return unary([](const torch::Tensor& x) { return torch::softmax(x, -1); });
    };
    t["Prelu"] = [](Builder&) { return binary(prelu_last_dim); };
    t["LeakyRelu"] = [](Builder& b) {
      const double alpha = b.attrs().real("alpha", 0.2);
      return [alpha](const Tensors& in) { return Tensors{torch::leaky_relu(in[0], alpha)}; };
    };
    t["Mean"] = [](Builder& b) {
      std::vector<int64_t> axes = int_values(b.require_constant(1, "the axes"));
      const bool keep = b.attrs().boolean("keep_dims");
      return [axes, keep](const Tensors& in) { return Tensors{torch::mean(in[0], axes, keep)}; };
    };
    t["Sum"] = [](Builder& b) {
      std::vector<int64_t> axes = int_values(b.require_constant(1, "the axes"));
      const bool keep = b.attrs().boolean("keep_dims");
      return [axes, keep](const Tensors& in) { return Tensors{torch::sum(in[0], axes, keep)}; };
    };
    t["Reshape"] = [](Builder& b) -> Exec {
      if (std::optional<torch::Tensor> shape = b.constant(1)) {
        std::vector<int64_t> dims = int_values(*shape);  // read once, not per run
        return [dims](const Tensors& in) { return Tensors{in[0].reshape(dims)}; };
      }
      return [](const Tensors& in) { return Tensors{in[0].reshape(int_values(in[1]))}; };
    };
    t["Pad"] = [](Builder& b) {
      std::vector<int64_t> p = int_values(b.require_constant(1, "the paddings"));
      std::vector<int64_t> pad;  // torch wants the last dimension first
      for (size_t i = p.size(); i >= 2; i -= 2) {
        pad.push_back(p[i - 2]);
        pad.push_back(p[i - 1]);
      }
      double value = 0;
      if (b.num_inputs() > 2) value = b.require_constant(2, "the pad value").item<double>();
      return [pad, value](const Tensors& in) {
        return Tensors{torch::constant_pad_nd(in[0], pad, value)};
      };
    };
    t["PadV2"] = t["Pad"];
    t["ConcatV2"] = [](Builder& b) {
      b.need_inputs(2);
      const size_t n = b.num_inputs() - 1;
      const int64_t axis = b.require_constant(n, "the axis").item<int64_t>();
      return [n, axis](const Tensors& in) {
        Tensors parts(in.begin(), in.begin() + n);
        return Tensors{torch::cat(parts, normalize_axis(axis, parts[0].dim()))};
      };
    };
    t["ExpandDims"] = [](Builder& b) {
      const int64_t axis = b.require_constant(1, "the axis").item<int64_t>();
      return [axis](const Tensors& in) {
        return Tensors{in[0].unsqueeze(normalize_axis(axis, in[0].dim() + 1))};
      };
    };
    t["Squeeze"] = [](Builder& b) {
      std::vector<int64_t> dims = b.attrs().ints("squeeze_dims");
      return [dims](const Tensors& in) {
        torch::Tensor x = in[0];
        if (dims.empty()) return Tensors{x.squeeze()};
        std::vector<int64_t> d;
        for (int64_t v : dims) d.push_back(normalize_axis(v, x.dim()));
        std::sort(d.rbegin(), d.rend());
        for (int64_t v : d) x = x.squeeze(v);
        return Tensors{x};
      };
    };
    t["Cast"] = [](Builder& b) {
      torch::ScalarType type = dtype_of(b.attrs().type("DstT"), b.where());
      return [type](const Tensors& in) { return Tensors{in[0].to(type)}; };
    };
    t["StridedSlice"] = [](Builder& b) {
      std::vector<int64_t> begin = int_values(b.require_constant(1, "begin"));
      std::vector<int64_t> end = int_values(b.require_constant(2, "end"));
      std::vector<int64_t> strides = int_values(b.require_constant(3, "strides"));
      if (begin.size() != end.size() || begin.size() != strides.size()) {
        fail_model("StridedSlice begin/end/strides differ in length " + b.where());
      }
      const Attrs& a = b.attrs();
      int64_t masks[5] = {a.integer("begin_mask"), a.integer("end_mask"),
                          a.integer("ellipsis_mask"), a.integer("new_axis_mask"),
                          a.integer("shrink_axis_mask")};
      return [=](const Tensors& in) {
        return Tensors{strided_slice(in[0], begin, end, strides, masks[0], masks[1], masks[2],
                                     masks[3], masks[4])};
      };
    };
    t["GatherV2"] = [](Builder& b) {
      const int64_t axis = b.require_constant(2, "the axis").item<int64_t>();
      if (b.attrs().integer("batch_dims") != 0)
        fail_model("GatherV2 batch_dims unsupported " + b.where());
      return [axis](const Tensors& in) {
        const torch::Tensor& params = in[0];
        const int64_t ax = normalize_axis(axis, params.dim());
        torch::Tensor idx = in[1].to(torch::kLong);
        std::vector<int64_t> shape(params.sizes().begin(), params.sizes().begin() + ax);
        for (int64_t s : idx.sizes()) shape.push_back(s);
        for (int64_t i = ax + 1; i < params.dim(); ++i) shape.push_back(params.size(i));
        return Tensors{params.index_select(ax, idx.flatten()).reshape(shape)};
      };
    };
    t["TopKV2"] = [](Builder& b) {
      const int64_t k = b.require_constant(1, "k").item<int64_t>();
      const bool sorted = b.attrs().boolean("sorted", true);
      return [k, sorted](const Tensors& in) {
        auto [values, indices] = torch::topk(in[0], k, -1, true, sorted);
        return Tensors{values, indices.to(torch::kInt)};
      };
    };
    t["Shape"] = [](Builder&) {
      return [](const Tensors& in) {
        std::vector<int64_t> s(in[0].sizes().begin(), in[0].sizes().end());
        return Tensors{torch::tensor(s, torch::kLong).to(torch::kInt)};
      };
    };
    t["Transpose"] = [](Builder& b) {
      std::vector<int64_t> perm = int_values(b.require_constant(1, "the permutation"));
      return [perm](const Tensors& in) { return Tensors{in[0].permute(perm)}; };
    };
    t["Pack"] = [](Builder& b) {
      const int64_t axis = b.attrs().integer("axis");
      return [axis](const Tensors& in) {
        return Tensors{torch::stack(in, normalize_axis(axis, in[0].dim() + 1))};
      };
    };
    t["Split"] = [](Builder& b) {
      const int64_t n = b.attrs().integer("num_split", 1);
      const int64_t axis = b.require_constant(0, "the axis").item<int64_t>();
      return [n, axis](const Tensors& in) {
        const int64_t size = in[1].size(normalize_axis(axis, in[1].dim()));
        if (n <= 0 || size % n != 0) {
          throw Error(ErrorCode::kInvalidArgument, "Split: the axis does not divide evenly");
        }
        return split_sizes(in[1], axis, std::vector<int64_t>(n, size / n));
      };
    };
    t["SplitV"] = [](Builder& b) {
      const std::vector<int64_t> sizes = int_values(b.require_constant(1, "the sizes"));
      const int64_t axis = b.require_constant(2, "the axis").item<int64_t>();
      return [sizes, axis](const Tensors& in) { return split_sizes(in[0], axis, sizes); };
    };
    t["Slice"] = [](Builder&) {
      return [](const Tensors& in) {
        const std::vector<int64_t> begin = int_values(in[1]), size = int_values(in[2]);
        if (begin.size() != size.size() || static_cast<int64_t>(begin.size()) != in[0].dim()) {
          throw Error(ErrorCode::kInvalidArgument, "Slice: begin and size must match the rank");
        }
        torch::Tensor x = in[0];
        for (size_t d = 0; d < begin.size(); ++d) {
          const int64_t end = size[d] < 0 ? x.size(d) : begin[d] + size[d];  // -1 = to the end
          if (begin[d] < 0 || end > x.size(d) || end < begin[d]) {
            throw Error(ErrorCode::kInvalidArgument, "Slice: out of range");
          }
          x = x.slice(static_cast<int64_t>(d), begin[d], end);
        }
        return Tensors{x};
      };
    };
    t["BroadcastTo"] = [](Builder&) {
      return [](const Tensors& in) { return Tensors{in[0].expand(int_values(in[1]))}; };
    };
    t["SpaceToBatchND"] = [](Builder&) {
      return [](const Tensors& in) {
        return Tensors{space_to_batch(in[0], int_values(in[1]), int_values(in[2]))};
      };
    };
    t["BatchToSpaceND"] = [](Builder&) {
      return [](const Tensors& in) {
        return Tensors{batch_to_space(in[0], int_values(in[1]), int_values(in[2]))};
      };
    };
    // tf.cond as the converter exports it: Switch forwards its data to output 1 (pred true) or
    // 0; the other output is dead (an undefined tensor), and so is every node reading it
    // (run()), except Merge, which forwards its first live input and that input's index.
    t["Switch"] = [](Builder&) {
      return [](const Tensors& in) {
        if (in[1].numel() != 1) throw Error(ErrorCode::kInvalidArgument, "Switch: pred not scalar");
        return in[1].item<bool>() ? Tensors{torch::Tensor(), in[0]}
                                  : Tensors{in[0], torch::Tensor()};
      };
    };
    t["Merge"] = [](Builder&) {
      return [](const Tensors& in) {
        for (size_t k = 0; k < in.size(); ++k) {
          if (in[k].defined()) {
            return Tensors{in[k], torch::tensor(static_cast<int32_t>(k), torch::kInt)};
          }
        }
        throw Error(ErrorCode::kInternal, "Merge: no live input");  // run() skips it then
      };
    };
    // Only control edges (dropped) lead to and from a NoOp.
    t["NoOp"] = [](Builder&) { return [](const Tensors&) { return Tensors{}; }; };
    return t;
  }();
  return table;
}

// A torch failure's message without its C++ backtrace. Torch's checks may surface as c10::Error
// or as plain std::runtime_error depending on how libtorch was built, so both are handled.
std::string torch_message(const std::exception& e) {
  if (const auto* c10 = dynamic_cast<const c10::Error*>(&e)) return c10->what_without_backtrace();
  std::string msg = e.what();
  const size_t cut = msg.find("\nException raised from");
  return cut == std::string::npos ? msg : msg.substr(0, cut);
}

std::pair<std::string, int> split_output(const std::string& name) {
  const size_t colon = name.rfind(':');
  if (colon != std::string::npos && colon + 1 < name.size() &&
      std::all_of(name.begin() + colon + 1, name.end(), ::isdigit)) {
    return {name.substr(0, colon), std::stoi(name.substr(colon + 1))};
  }
  return {name, 0};
}

std::string output_label(const std::string& node, int slot) {
  return slot == 0 ? node : node + ":" + std::to_string(slot);
}

}  // namespace

GraphModel::GraphModel() = default;
GraphModel::~GraphModel() = default;

std::shared_ptr<const GraphModel> GraphModel::load(const std::filesystem::path& model_json) {
  const std::string file = model_json.string();
  const Json root = read_model_json(model_json);
  torch::NoGradGuard no_grad;
  auto model = std::make_shared<GraphModel>();
  try {
    const Json& graph = root.at("modelTopology").at("node");
    std::map<std::string, torch::Tensor> weights =
        read_weights(root.contains("weightsManifest") ? root["weightsManifest"] : Json(),
                     model_json.parent_path());

    // Index the nodes, then order them so every input comes first (the file's order is not
    // guaranteed to be topological).
    std::map<std::string, size_t> by_name;
    for (size_t i = 0; i < graph.size(); ++i) by_name[graph[i].at("name").get<std::string>()] = i;
    std::vector<size_t> order;
    std::vector<int> state(graph.size(), 0);  // 0 new, 1 visiting, 2 done
    std::function<void(size_t)> visit = [&](size_t i) {
      if (state[i] == 2) return;
      if (state[i] == 1)
        fail_model(file + ": cycle through node '" + graph[i]["name"].get<std::string>() + "'");
      state[i] = 1;
      if (graph[i].contains("input")) {
        for (const Json& inp : graph[i]["input"]) {
          std::string s = inp.get<std::string>();
          if (!s.empty() && s[0] == '^') s = s.substr(1);
          std::string src = split_output(s).first;
          auto it = by_name.find(src);
          if (it == by_name.end()) {
            fail_model(file + ": node '" + graph[i]["name"].get<std::string>() +
                       "' reads unknown node '" + src + "'");
          }
          visit(it->second);
        }
      }
      state[i] = 2;
      order.push_back(i);
    };
    for (size_t i = 0; i < graph.size(); ++i) visit(i);

    const auto& ops = op_table();
    for (size_t gi : order) {
      const Json& j = graph[gi];
      auto node = std::make_unique<Node>();
      node->name = j.at("name").get<std::string>();
      node->op = j.at("op").get<std::string>();
      const std::string where = "at node '" + node->name + "' (" + node->op + ") in " + file;
      if (j.contains("input")) {
        for (const Json& inp : j["input"]) {
          std::string s = inp.get<std::string>();
          if (!s.empty() && s[0] == '^') continue;
          auto [src, slot] = split_output(s);
          node->inputs.push_back({model->index_.at(src), slot});
        }
      }
      if (node->op == "Const") {
        auto it = weights.find(node->name);
        if (it == weights.end()) fail_model("no weight data for constant " + where);
        node->constant = {it->second};
      } else if (node->op == "Placeholder") {
        const Json& attr = j.contains("attr") ? j["attr"] : Json::object();
        if (attr.contains("shape") && attr["shape"].contains("shape") &&
            attr["shape"]["shape"].contains("dim")) {
          for (const Json& d : attr["shape"]["shape"]["dim"]) {
            const Json& s = d.contains("size") ? d["size"] : Json("-1");
            node->placeholder_shape.push_back(s.is_string() ? std::stoll(s.get<std::string>())
                                                            : s.get<int64_t>());
          }
        }
        model->inputs_.push_back(node->name);
      } else {
        auto op = ops.find(node->op);
        if (op == ops.end()) {
          throw Error(ErrorCode::kInvalidArgument, "tfjs model: unsupported op '" + node->op +
                                                       "' at node '" + node->name + "' in " + file);
        }
        Builder builder(*node, j, model->nodes_);
        try {
          node->fn = op->second(builder);
        } catch (const Error&) {
          throw;
        } catch (const std::exception& e) {
          fail_model("cannot prepare " + where + ": " + torch_message(e));
        }
        // Fold nodes whose inputs are all constants (shape arithmetic, slices of constants).
        bool all_const = !node->inputs.empty();
        Tensors args;
        for (const InputRef& r : node->inputs) {
          const Node& src = *model->nodes_[r.node];
          if (src.constant.empty()) {
            all_const = false;
            break;
          }
          if (r.slot >= static_cast<int>(src.constant.size()))
            fail_model("bad input slot " + where);
          args.push_back(src.constant[r.slot]);
        }
        if (all_const) {
          try {
            Tensors folded = node->fn(args);
            // A Switch of constants keeps running: its dead output has no constant value.
            if (std::all_of(folded.begin(), folded.end(),
                            [](const torch::Tensor& t) { return t.defined(); })) {
              node->constant = std::move(folded);
            }
          } catch (const Error&) {
            throw;
          } catch (const std::exception& e) {
            fail_model("cannot evaluate constant " + where + ": " + torch_message(e));
          }
        }
      }
      model->index_[node->name] = static_cast<int>(model->nodes_.size());
      model->nodes_.push_back(std::move(node));
    }

    // Outputs: the signature's, else the sinks (non-constant nodes nobody reads).
    if (root.contains("signature") && root["signature"].contains("outputs")) {
      for (const auto& [key, out] : root["signature"]["outputs"].items()) {
        auto [node, slot] = split_output(out.at("name").get<std::string>());
        if (!model->index_.count(node))
          fail_model(file + ": signature names unknown node '" + node + "'");
        model->outputs_.push_back(output_label(node, slot));
      }
    }
    if (model->outputs_.empty()) {
      std::set<int> read;
      for (const auto& n : model->nodes_) {
        for (const InputRef& r : n->inputs) read.insert(r.node);
      }
      for (size_t i = 0; i < model->nodes_.size(); ++i) {
        const Node& n = *model->nodes_[i];
        if (!read.count(static_cast<int>(i)) && n.op != "Const") model->outputs_.push_back(n.name);
      }
      std::sort(model->outputs_.begin(), model->outputs_.end());
    }
  } catch (const Json::exception& e) {
    fail_model(file + " is malformed: " + e.what());
  }
  spdlog::debug("tfjs: loaded {} ({} nodes, {} inputs, {} outputs)", file, model->nodes_.size(),
                model->inputs_.size(), model->outputs_.size());
  return model;
}

std::map<std::string, torch::Tensor> GraphModel::run(
    const std::map<std::string, torch::Tensor>& inputs,
    const std::vector<std::string>& outputs) const {
  const std::vector<std::string>& wanted = outputs.empty() ? outputs_ : outputs;
  std::vector<InputRef> targets;
  for (const std::string& name : wanted) {
    auto [node, slot] = split_output(name);
    auto it = index_.find(node);
    if (it == index_.end()) {
      throw Error(ErrorCode::kInvalidArgument, "tfjs model: no node named '" + node + "'");
    }
    targets.push_back({it->second, slot});
  }

  // Only the nodes the requested outputs depend on run; each value is dropped after its last
  // reader so large intermediates do not pile up.
  const int n = static_cast<int>(nodes_.size());
  std::vector<int> readers(n, 0);
  std::vector<char> needed(n, 0);
  std::vector<int> stack;
  for (const InputRef& t : targets) stack.push_back(t.node);
  while (!stack.empty()) {
    int i = stack.back();
    stack.pop_back();
    if (needed[i]) continue;
    needed[i] = 1;
    if (!nodes_[i]->constant.empty()) continue;
    for (const InputRef& r : nodes_[i]->inputs) stack.push_back(r.node);
  }
  for (int i = 0; i < n; ++i) {
    if (!needed[i] || !nodes_[i]->constant.empty()) continue;
    for (const InputRef& r : nodes_[i]->inputs) ++readers[r.node];
  }
  for (const InputRef& t : targets) readers[t.node] += 1 << 20;  // never dropped

  std::vector<Tensors> values(n);
  std::vector<char> dead(n, 0);
  for (int i = 0; i < n; ++i) {
    const Node& node = *nodes_[i];
    if (!needed[i] || !node.constant.empty()) continue;
    if (node.op == "Placeholder") {
      auto it = inputs.find(node.name);
      if (it == inputs.end()) {
        throw Error(ErrorCode::kInvalidArgument, "tfjs model: missing input '" + node.name + "'");
      }
      const torch::Tensor& x = it->second;
      if (!x.defined() || x.scalar_type() != torch::kFloat) {
        throw Error(ErrorCode::kInvalidArgument,
                    "tfjs model: input '" + node.name + "' must be a float32 tensor");
      }
      bool ok = node.placeholder_shape.empty() ||
                x.dim() == static_cast<int64_t>(node.placeholder_shape.size());
      for (size_t d = 0; ok && d < node.placeholder_shape.size(); ++d) {
        ok = node.placeholder_shape[d] < 0 || node.placeholder_shape[d] == x.size(d);
      }
      if (!ok) {
        std::ostringstream msg;
        msg << "tfjs model: input '" << node.name << "' has shape " << x.sizes() << ", expected "
            << torch::IntArrayRef(node.placeholder_shape) << " (-1 = any)";
        throw Error(ErrorCode::kInvalidArgument, msg.str());
      }
      values[i] = {x};
      continue;
    }
    Tensors args;
    args.reserve(node.inputs.size());
    size_t dead_inputs = 0;
    for (const InputRef& r : node.inputs) {
      const Node& src = *nodes_[r.node];
      if (dead[r.node]) {
        ++dead_inputs;
        args.emplace_back();
        continue;
      }
      const Tensors& v = src.constant.empty() ? values[r.node] : src.constant;
      if (r.slot >= static_cast<int>(v.size())) {
        throw Error(ErrorCode::kInternal, "tfjs model: node '" + node.name +
                                              "' reads missing output " +
                                              output_label(src.name, r.slot));
      }
      if (!v[r.slot].defined()) ++dead_inputs;  // the output of a Switch that went the other way
      args.push_back(v[r.slot]);
    }
    // TensorFlow's dead-tensor rule: a node on the branch not taken does not run.
    const bool merge = node.op == "Merge";
    if (merge ? dead_inputs == args.size() : dead_inputs > 0) {
      dead[i] = 1;
    } else {
      try {
        values[i] = node.fn(args);
      } catch (const Error& e) {
        throw Error(e.code(),
                    "tfjs model: node '" + node.name + "' (" + node.op + "): " + e.what());
      } catch (const std::exception& e) {
        throw Error(ErrorCode::kInvalidArgument, "tfjs model: node '" + node.name + "' (" +
                                                     node.op + ") failed: " + torch_message(e));
      }
    }
    for (const InputRef& r : node.inputs) {
      if (--readers[r.node] == 0) values[r.node].clear();
    }
  }

  std::map<std::string, torch::Tensor> result;
  for (size_t k = 0; k < wanted.size(); ++k) {
    const Node& node = *nodes_[targets[k].node];
    const Tensors& v = node.constant.empty() ? values[targets[k].node] : node.constant;
    if (dead[targets[k].node] ||
        (targets[k].slot < static_cast<int>(v.size()) && !v[targets[k].slot].defined())) {
      throw Error(ErrorCode::kInvalidArgument,
                  "tfjs model: node '" + node.name + "' is on a conditional branch not taken");
    }
    if (targets[k].slot >= static_cast<int>(v.size())) {
      throw Error(
          ErrorCode::kInvalidArgument,
          "tfjs model: node '" + node.name + "' has no output " + std::to_string(targets[k].slot));
    }
    result[wanted[k]] = v[targets[k].slot];
  }
  return result;
}

std::vector<std::string> GraphModel::input_names() const {
  return inputs_;
}

std::vector<std::string> GraphModel::output_names() const {
  return outputs_;
}

std::vector<std::string> GraphModel::node_names() const {
  std::vector<std::string> names;
  names.reserve(nodes_.size());
  for (const auto& n : nodes_) names.push_back(n->name);
  return names;
}

std::string GraphModel::op_of(const std::string& node) const {
  auto it = index_.find(node);
  if (it == index_.end()) {
    throw Error(ErrorCode::kInvalidArgument, "tfjs model: no node named '" + node + "'");
  }
  return nodes_[it->second]->op;
}

}  // namespace p3d::tfjs
