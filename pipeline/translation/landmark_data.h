#pragma once
// Landmark geometry shared by training, evaluation and inference: the mirror table, the
// three-point affine alignment to the mean face, the 512 px training frame, and readers for
// the 300-W CSV and plain 68-line "x y" files. Torch-free.

#include <Eigen/Dense>
#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "pipeline/translation/landmark_translator.h"

namespace p3d::translation {

// Side of the frame the authors' code normalises landmarks over ([-1, 1] <-> [0, 512]).
constexpr double kFrameSize = 512.0;

// The three alignment anchors: image-left eye centre (mean of 36-41), image-right eye
// centre (42-47) and mouth centre (mean of the outer lip, 48-59).
std::array<Point2, 3> anchor_points(const Landmarks& points);

// 2x3 affine matrix [A | t] mapping the anchors of `points` exactly onto `target_anchors`.
// Throws p3d::Error(kInvalidArgument) when the anchors are (nearly) collinear.
using Affine = Eigen::Matrix<double, 2, 3>;
Affine alignment_transform(const Landmarks& points, const std::array<Point2, 3>& target_anchors);
Affine invert_affine(const Affine& affine);
Landmarks apply_affine(const Affine& affine, const Landmarks& points);

// Checks 68 finite points; `what` names the set in the error message.
void validate_landmarks(const Landmarks& points, const std::string& what);

// Similarity map of a landmark set into the 512 px training frame: the points' bounding box
// centred, its long side 320 px. Jitter is applied in this frame.
Landmarks to_training_frame(const Landmarks& points);

// Aligned 512 px frame <-> the network's flat 136-vector in [-1, 1] (x0, y0, x1, y1, ...).
Eigen::VectorXd to_normalised_vector(const Landmarks& points);
Landmarks from_normalised_vector(const Eigen::VectorXd& vector);

// One landmark set read from a file, with an id that names its origin ("file.csv:row").
struct LandmarkSample {
  std::string id;
  Landmarks points;
};

// 300-W CSV (image_name,scale,center_w,center_h,original_0_x,original_0_y,...): one sample a row.
std::vector<LandmarkSample> read_300w_csv(const std::filesystem::path& path);
// 68 lines "x y".
LandmarkSample read_points_file(const std::filesystem::path& path);
// A .csv file, a points file, or a folder of *.txt points files (natural order: 2 before 10).
std::vector<LandmarkSample> read_landmark_source(const std::filesystem::path& path);

// Reads every source; with `descriptions`, one line per source for the model's metadata:
// "PATH: N sets, sha256 HEX" (a folder's hash covers its files' names and hashes).
std::vector<LandmarkSample> read_landmark_sources(const std::vector<std::filesystem::path>& paths,
                                                  std::vector<std::string>* descriptions);

// "a.csv,b.csv" -> {a.csv, b.csv} (empty items dropped): the CLI's list flags.
std::vector<std::filesystem::path> split_path_list(const std::string& comma_separated);

// Development data for training and evaluation (never needed by the product): the folder
// $PORTRAIT3D_DATA_DIR, else <exe dir>/../../shared/data (the checkout's sibling), holding
// landmarks/300w/*.csv and landmarks/caricature/.
struct DefaultSources {
  std::vector<std::filesystem::path> photos, art;
};
DefaultSources default_landmark_sources();

}  // namespace p3d::translation
