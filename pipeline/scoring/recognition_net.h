#pragma once
// A second face recogniser for scoring only: dlib's ResNet face descriptor (128-d, 150 px
// input) as @vladmandic/face-api ships it (asset faceapi_recognition_json, weights only; the
// architecture is face-api's FaceRecognitionNet). The texture loss optimises faceres
// (texture/identity_term.h), so a score by faceres alone could rise without the face being
// more recognisable; this network never enters any loss. Torch-free interface.

#include <vector>

#include <opencv2/core.hpp>

namespace p3d::scoring {

// The descriptor of an 8-bit BGR face crop (framed as the scores frame faces: descriptors.h),
// resized to 150 x 150. The model loads once per process; thread-safe. Throws
// p3d::Error(kInvalidArgument) for another image type, kAssetMissing without the model.
std::vector<float> recognition_descriptor(const cv::Mat& face);

// The same on an RGB float tensor's worth of data, for the parity test against face-api:
// `rgb150` is 150 x 150 x 3 float32 in [0, 255] (CV_32FC3, RGB order).
std::vector<float> recognition_descriptor_rgb(const cv::Mat& rgb150);

}  // namespace p3d::scoring
