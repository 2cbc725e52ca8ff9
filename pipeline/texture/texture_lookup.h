#pragma once
// Differentiable texture lookup through fixed per-view buffers. The mesh does not move during
// texture optimisation, so each view is rasterised once (texel coordinates + coverage) and only
// the bilinear lookup of the texture runs per iteration; gradients reach the texture alone.

#include <torch/torch.h>

#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"

namespace p3d::texture {

// One rasterised view as tensors, ready for grid_sample.
struct ViewSampler {
  torch::Tensor grid;      // [1, H, W, 2] texture coordinates in grid_sample's [-1, 1] range
  torch::Tensor coverage;  // [1, 1, H, W] fraction of each pixel the mesh covers, [0, 1]
  int64_t height() const { return grid.size(1); }
  int64_t width() const { return grid.size(2); }
};

// uv: CV_32FC2, texture coordinates with (0, 0) the top-left corner of the texture image and
// (1, 1) its bottom-right corner (u along columns, v along rows). coverage: CV_32FC1 in [0, 1],
// same size. Pixels with zero coverage may hold any uv. Throws p3d::Error on a type or size
// mismatch.
ViewSampler make_view_sampler(const cv::Mat& uv, const cv::Mat& coverage);

// The 2D baseline's view: the texture map itself, size x size. uv is the identity (each pixel
// looks at its own place in the map) and coverage is the part of the map that the mesh's UV
// triangles cover, antialiased as the rasteriser covers views.
ViewSampler flat_view_sampler(const render::Mesh& mesh, int size);

// How many texels of a T x T texture one pixel of the view spans: the median over the fully
// covered pixels of the lookup's step to the next pixel, across and down. 1 = the view resolves
// every texel; 4 = a texel in 16 is sampled at full weight, the rest only through neighbours.
double texels_per_pixel(const ViewSampler& view, int64_t texture_size);

// texture: [1, C, T, T] (any float range, any T). Returns [1, C, H, W] = bilinear(texture, uv).
torch::Tensor lookup(const torch::Tensor& texture, const ViewSampler& view);

// colour: [1, 3, H, W] (a lookup); background: [3] colour behind the mesh. Returns
// coverage * colour + (1 - coverage) * background.
torch::Tensor composite(const torch::Tensor& colour, const ViewSampler& view,
                        const torch::Tensor& background);

// texture: [1, 3, T, T]. composite(lookup(texture, view), view, background).
torch::Tensor render_view(const torch::Tensor& texture, const ViewSampler& view,
                          const torch::Tensor& background);

}  // namespace p3d::texture
