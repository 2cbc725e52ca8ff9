#pragma once
// The STROTSS loss (Kolkin et al., CVPR 2019) as its reference code computes it: hypercolumns
// (raw RGB + feature layers, each bilinearly sampled at the same pixel locations), relaxed EMD
// on cosine distance for style, mean/covariance moments, a palette term on decorrelated RGB and
// a self-similarity content term. Hypercolumn sets are [N, C] matrices, RGB in the first three
// channels.

#include <torch/torch.h>

#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace p3d::texture {

// Number format of the loss's large matrix products (the cost matrices and the covariance),
// which are most of an iteration's work: bfloat16 inputs with float32 accumulation (oneDNN's
// AVX-512 BF16 kernels) are about 3x faster than float32 on CPUs that have them. Every other
// operation, the moments' means and the optimiser stay in float32.
enum class Precision { kFloat32, kBFloat16 };

// "float32", "bfloat16", or "auto": bfloat16 where the CPU has AVX-512 BF16 instructions (without
// them bfloat16 products are emulated and slower than float32). Throws
// p3d::Error(kInvalidArgument) for another name.
Precision parse_precision(const std::string& name);
const char* precision_name(Precision precision);
// A job's choice: `name` when set, else $PORTRAIT3D_TEXTURE_PRECISION when set, else "auto".
Precision resolve_precision(const std::string& name);

// Pixel locations to sample: a strided grid with a random offset over the pixels where `mask`
// ([H, W] bool) is set, shuffled, the first `count` kept (fewer when the mask is small). The
// stride is chosen so that the grid holds about `count` masked pixels. Returns [N, 2] float
// (x, y) pixel indices.
torch::Tensor draw_locations(const torch::Tensor& mask, int64_t count, std::mt19937_64& rng);

// `count` locations drawn uniformly without replacement from the masked pixels ([N, 2] as above).
torch::Tensor draw_random_locations(const torch::Tensor& mask, int64_t count, std::mt19937_64& rng);

// maps: [1, C_l, H_l, W_l] tensors of one image of size height x width (any resolution each);
// locations: [N, 2] (x, y) pixel indices of that image. Each map is sampled bilinearly at the
// pixel centres; returns the [N, sum C_l] hypercolumns.
torch::Tensor sample_hypercolumns(const std::vector<torch::Tensor>& maps,
                                  const torch::Tensor& locations, int64_t height, int64_t width);

// 1 - cos(x_i, y_j): [N, M] from [N, C] and [M, C].
torch::Tensor cosine_distance(const torch::Tensor& x, const torch::Tensor& y,
                              Precision precision = Precision::kFloat32);
// sqrt(clamp(|x_i - y_j|^2, 1e-5, 1e5) / C), the reference's Euclidean cost.
torch::Tensor euclidean_distance(const torch::Tensor& x, const torch::Tensor& y);
// max(mean_i min_j C_ij, mean_j min_i C_ij).
torch::Tensor relaxed_emd(const torch::Tensor& cost);

// Relaxed EMD on cosine distance of two hypercolumn sets.
torch::Tensor style_term(const torch::Tensor& x, const torch::Tensor& y,
                         Precision precision = Precision::kFloat32);
// mean|mu_x - mu_y| + mean|Sigma_x - Sigma_y| over the channels (unbiased covariance).
torch::Tensor moment_term(const torch::Tensor& x, const torch::Tensor& y,
                          Precision precision = Precision::kFloat32);
// Relaxed EMD on the first three channels in the reference's decorrelated colour space with
// cost cosine + Euclidean distance.
torch::Tensor palette_term(const torch::Tensor& x, const torch::Tensor& y);
// Self-similarity: cosine-distance matrices of x and of y over their own rows, each column
// normalised to sum 1; mean|Mx - My| times the row count. x and y are paired row by row.
torch::Tensor content_term(const torch::Tensor& x, const torch::Tensor& y,
                           Precision precision = Precision::kFloat32);

// What the loss needs of the style hypercolumns, computed once per job: the unit rows for the
// cosine costs, the moments, the decorrelated palette.
struct StyleTarget {
  torch::Tensor columns;     // [M, C]
  torch::Tensor unit;        // rows scaled to unit length
  torch::Tensor mean;        // [1, C]
  torch::Tensor covariance;  // [C, C], unbiased
  torch::Tensor palette;     // [M, 3] first three channels, decorrelated colour space
};
StyleTarget make_style_target(const torch::Tensor& style);

struct StrotssTerms {
  torch::Tensor content, style, moment, palette, total;
};

// total = (cw * content + sw * (style + moment + palette / max(cw, 1))) / (cw + 2) with
// cw = content_weight, sw = style_weight (the reference has sw = 1).
// output, content: [N, C] paired hypercolumns of a stylized view and its content view;
// style: from the [M, C] hypercolumns of the style image.
StrotssTerms strotss_loss(const torch::Tensor& output, const torch::Tensor& content,
                          const StyleTarget& style, double content_weight,
                          double style_weight = 1.0, Precision precision = Precision::kFloat32);

}  // namespace p3d::texture
