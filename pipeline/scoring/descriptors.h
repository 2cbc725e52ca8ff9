#pragma once
// What a result is scored by (a job's result.json, `portrait3d eval`), behind a torch-free
// interface.
//  - Identity: the faceres descriptor (face::identity_descriptor) of the frontal render against
//    that of the content photo's face framed the same way (frontal_photo_face), by cosine.
//  - Style: style_descriptor of the render's face region against that of the artwork's face
//    region (texture::style_face_region): colour statistics plus feature correlations of
//    BlazeFace, a network the texture stage is not compared with, so the score is not the
//    loss the optimiser lowered.

#include <vector>

#include <opencv2/core.hpp>

#include "pipeline/render/mesh.h"
#include "proto/job.h"

namespace p3d::scoring {

// Renders and reference crops are scored at this size: above faceres' 224 input.
constexpr int kScoreSize = 256;

// The descriptors and framing above in one sentence, for the records that carry scores.
extern const char* const kDescriptorNote;

// Cosine of the angle between a and b; 0 when either is zero. Throws p3d::Error(kInternal)
// when the sizes differ.
double cosine_similarity(const std::vector<float>& a, const std::vector<float>& b);

// The style of an image's face region (mask CV_8U, non-zero inside, the image's size), as one
// vector of four blocks that count alike in its Euclidean distance:
//  1. colour: the mean and the square root of the covariance of CIELAB over the region, in
//     units of 100 (so L spans 1), 12 values;
//  2-4. the Gram matrices (mean over the region of f f^T) of BlazeFace's first three ReLU
//     layers, each scaled to unit Frobenius norm: which features occur together (texture,
//     strokes), not how strongly the image excites them.
// Throws p3d::Error(kInvalidArgument) for a bad image or mask or a region too small to
// describe.
std::vector<float> style_descriptor(const cv::Mat& bgr, const cv::Mat& mask);

// Minus the Euclidean distance of two style descriptors (larger = more alike).
double style_similarity(const std::vector<float>& a, const std::vector<float>& b);

// A photo's face as a frontal render frames a mesh: the `size` square in which
// render::orbit_camera(mesh, 0, 0) shows `mesh` (in the photo's frame, its larger side
// filling 0.9), the photo where the mesh covers it and white elsewhere, as renders are on
// white. So a content photo and the renders of its results are cropped alike.
cv::Mat frontal_photo_face(const cv::Mat& photo, const render::Mesh& mesh, int size);

// The references a result is scored against: the content photo's identity (its face framed as
// the frontal render frames `content_mesh`, kScoreSize) and the style of the artwork's face
// region (inside its landmarks' hull).
std::vector<float> content_identity(const cv::Mat& content, const render::Mesh& content_mesh);
std::vector<float> artwork_style(const cv::Mat& style, const Landmarks68& style_landmarks);
// The style of a whole picture (the whole-portrait output, its photo, its artwork): every
// pixel, the picture scaled to kScoreSize on its long side.
std::vector<float> image_style(const cv::Mat& bgr);

// The identity descriptor of a frontal render (8-bit BGR on white, framed as
// frontal_photo_face frames the photo).
std::vector<float> render_identity(const cv::Mat& image);

// A frontal render's descriptors: `image` 8-bit BGR on white, `coverage` CV_32F in [0, 1] (the
// render's face region is where it is at least 1/2).
struct RenderDescriptors {
  std::vector<float> identity, style;
};
RenderDescriptors describe_render(const cv::Mat& image, const cv::Mat& coverage);

// A render against its references: identity cosine (1 = the same face descriptor) and style
// distance (0 = the same style descriptor).
struct Scores {
  double identity_cosine = 0;
  double style_distance = 0;
};
Scores score(const RenderDescriptors& render, const std::vector<float>& identity,
             const std::vector<float>& style);

}  // namespace p3d::scoring
