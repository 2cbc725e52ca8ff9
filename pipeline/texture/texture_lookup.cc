#include "pipeline/texture/texture_lookup.h"

#include <string>

#include "pipeline/render/camera.h"
#include "pipeline/render/rasterizer.h"
#include "proto/error.h"

namespace p3d::texture {

namespace F = torch::nn::functional;

ViewSampler make_view_sampler(const cv::Mat& uv, const cv::Mat& coverage) {
  if (uv.empty() || uv.type() != CV_32FC2) {
    throw Error(ErrorCode::kInvalidArgument, "view buffers: uv must be a non-empty CV_32FC2 image");
  }
  if (coverage.type() != CV_32FC1 || coverage.size() != uv.size()) {
    throw Error(ErrorCode::kInvalidArgument,
                "view buffers: coverage must be CV_32FC1 of the uv image's size");
  }
  const int64_t h = uv.rows, w = uv.cols;
  ViewSampler view;
  // clone(): the cv::Mat may go away; align_corners=false maps uv 0..1 to the texture's outer
  // pixel edges, which matches texel-centre conventions of glTF-style UVs.
  view.grid =
      torch::from_blob(uv.isContinuous() ? uv.data : uv.clone().data, {1, h, w, 2}, torch::kFloat32)
              .clone() *
          2.0 -
      1.0;
  view.coverage = torch::from_blob(coverage.isContinuous() ? coverage.data : coverage.clone().data,
                                   {1, 1, h, w}, torch::kFloat32)
                      .clone()
                      .clamp(0.0, 1.0);
  return view;
}

ViewSampler flat_view_sampler(const render::Mesh& mesh, int size) {
  render::validate_mesh(mesh);
  // The mesh laid flat at its UVs, in the pixels of a size x size view (pixel centres at
  // integers), seen by the identity camera: its coverage is the UV chart.
  render::Mesh flat = mesh;
  flat.vertices.resize(mesh.uv.rows(), 3);
  for (Eigen::Index i = 0; i < mesh.uv.rows(); ++i) {
    flat.vertices.row(i) << mesh.uv(i, 0) * size - 0.5, mesh.uv(i, 1) * size - 0.5, 0.0;
  }
  const render::RenderBuffers buffers = render::render(flat, render::photo_camera(size, size));
  cv::Mat uv(size, size, CV_32FC2);
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      uv.at<cv::Vec2f>(y, x) = {(x + 0.5f) / size, (y + 0.5f) / size};
    }
  }
  return make_view_sampler(uv, buffers.coverage);
}

namespace {

// Lengths of the lookup's steps from each fully covered pixel to its neighbour along `dim`
// (0 = down, 1 = across) where that neighbour is fully covered too; grid units.
torch::Tensor lookup_steps(const torch::Tensor& grid, const torch::Tensor& inside, int64_t dim) {
  const int64_t n = grid.size(dim) - 1;
  return (grid.narrow(dim, 1, n) - grid.narrow(dim, 0, n))
      .norm(2, -1)
      .index({inside.narrow(dim, 1, n) & inside.narrow(dim, 0, n)});
}

}  // namespace

double texels_per_pixel(const ViewSampler& view, int64_t texture_size) {
  const torch::Tensor grid = view.grid[0];  // [H, W, 2], [-1, 1] spans the texture
  const torch::Tensor inside = view.coverage[0][0] > 0.999f;
  const torch::Tensor steps =
      torch::cat({lookup_steps(grid, inside, 0), lookup_steps(grid, inside, 1)});
  if (steps.numel() == 0) {
    throw Error(ErrorCode::kInvalidArgument, "texels_per_pixel: the view shows no mesh");
  }
  return steps.median().item<double>() * 0.5 * static_cast<double>(texture_size);
}

torch::Tensor lookup(const torch::Tensor& texture, const ViewSampler& view) {
  if (texture.dim() != 4 || texture.size(0) != 1) {
    throw Error(ErrorCode::kInternal, "lookup: texture must be [1, C, T, T]");
  }
  return F::grid_sample(texture, view.grid,
                        F::GridSampleFuncOptions()
                            .mode(torch::kBilinear)
                            .padding_mode(torch::kBorder)
                            .align_corners(false));
}

torch::Tensor composite(const torch::Tensor& colour, const ViewSampler& view,
                        const torch::Tensor& background) {
  return view.coverage * colour + (1.0 - view.coverage) * background.view({1, 3, 1, 1});
}

torch::Tensor render_view(const torch::Tensor& texture, const ViewSampler& view,
                          const torch::Tensor& background) {
  if (texture.dim() != 4 || texture.size(1) != 3) {
    throw Error(ErrorCode::kInternal, "render_view: texture must be [1, 3, T, T]");
  }
  return composite(lookup(texture, view), view, background);
}

}  // namespace p3d::texture
