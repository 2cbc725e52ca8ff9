#pragma once
// Mirror images of landmark sets and face meshes under a left-right flip, x -> axis - x
// (axis = width - 1 for an image flipped with cv::flip), with the points renumbered so that each
// keeps its meaning: the mirror of the image-left eye's outer corner is the image-right one's.

#include <array>
#include <vector>

#include "pipeline/face/face_detector.h"

namespace p3d::face {

// Index of each iBUG point's mirror image.
const std::array<int, 68>& landmark_mirror_table();
// For each point of a UV layout that is left-right symmetric about u = 0.5, the point nearest its
// mirror position (u -> 1 - u): the face mesh's layout, or a mesh subdivided from it.
std::vector<int> uv_mirror_table(const std::vector<std::array<double, 2>>& uv);
// uv_mirror_table of the 468-point face mesh (asset facemesh_coords), computed once.
const std::vector<int>& mesh_mirror_table();

Landmarks68 mirror_landmarks(const Landmarks68& points, double axis = 0);
Mesh468 mirror_mesh(const Mesh468& mesh, double axis = 0);

// FaceAnalyzer::analyze on the image and on its mirror image, the second mirrored back and the
// two averaged, landmarks and mesh (always computed). The models are not mirror-symmetric (a
// face and its mirror image read a few degrees apart); the average is, so a face and its
// mirror image get mirror-image results. Where the mirror image shows no face, or another one,
// the plain analysis is returned. Throws as FaceAnalyzer::analyze.
FaceResult analyze_with_mirror(const FaceAnalyzer& analyzer, const cv::Mat& bgr,
                               const FaceOptions& options);
// The same, from an analysis of `bgr` with `options` already made (with the mesh), so that it is
// not made twice.
FaceResult analyze_with_mirror(const FaceAnalyzer& analyzer, const cv::Mat& bgr,
                               const FaceOptions& options, FaceResult plain);

}  // namespace p3d::face
