#include "pipeline/translation/landmark_data.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "pipeline/core/assets.h"
#include "pipeline/core/comma_list.h"
#include "pipeline/core/sha256.h"
#include "proto/error.h"

namespace p3d::translation {
namespace {

namespace fs = std::filesystem;

[[noreturn]] void fail(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, message);
}

Point2 centroid(const Landmarks& points, int first, int last) {
  Point2 sum{0.0, 0.0};
  for (int i = first; i <= last; ++i) {
    sum[0] += points[i][0];
    sum[1] += points[i][1];
  }
  const double n = last - first + 1;
  return {sum[0] / n, sum[1] / n};
}

std::vector<std::string> split_csv_line(const std::string& line) {
  std::vector<std::string> fields;
  std::stringstream stream(line);
  std::string field;
  while (std::getline(stream, field, ',')) fields.push_back(field);
  return fields;
}

double parse_number(const std::string& text, const std::string& where) {
  try {
    size_t used = 0;
    const double value = std::stod(text, &used);
    if (used == 0 || !std::isfinite(value)) throw std::invalid_argument(text);
    return value;
  } catch (const std::exception&) {
    fail(where + ": '" + text + "' is not a number");
  }
}

// "12.txt" sorts after "2.txt": numeric stems compare as numbers.
bool natural_less(const fs::path& a, const fs::path& b) {
  const std::string sa = a.stem().string(), sb = b.stem().string();
  const bool na = !sa.empty() && std::all_of(sa.begin(), sa.end(), ::isdigit);
  const bool nb = !sb.empty() && std::all_of(sb.begin(), sb.end(), ::isdigit);
  if (na && nb && sa.size() != sb.size()) return sa.size() < sb.size();
  return sa < sb;
}

}  // namespace

std::array<Point2, 3> anchor_points(const Landmarks& points) {
  return {centroid(points, 36, 41), centroid(points, 42, 47), centroid(points, 48, 59)};
}

Affine alignment_transform(const Landmarks& points, const std::array<Point2, 3>& target_anchors) {
  const std::array<Point2, 3> source = anchor_points(points);
  // Rows [x y 1] of the source anchors; three correspondences fix the six unknowns exactly.
  Eigen::Matrix3d s;
  Eigen::Matrix<double, 3, 2> t;
  for (int i = 0; i < 3; ++i) {
    s.row(i) << source[i][0], source[i][1], 1.0;
    t.row(i) << target_anchors[i][0], target_anchors[i][1];
  }
  // Twice the triangle area against its squared size: ~0 when eyes and mouth are collinear.
  const double area2 = std::abs(s.determinant());
  const double size2 = (s.row(0) - s.row(2)).squaredNorm() + (s.row(1) - s.row(2)).squaredNorm();
  if (!(size2 > 0.0) || area2 < 1e-3 * size2) {
    fail("landmarks are degenerate: eye centres and mouth centre are (nearly) collinear");
  }
  const Eigen::Matrix<double, 3, 2> solution = s.partialPivLu().solve(t);
  return solution.transpose();
}

Affine invert_affine(const Affine& affine) {
  const Eigen::Matrix2d inverse = affine.leftCols<2>().inverse();
  Affine result;
  result.leftCols<2>() = inverse;
  result.col(2) = -inverse * affine.col(2);
  return result;
}

Landmarks apply_affine(const Affine& affine, const Landmarks& points) {
  Landmarks mapped(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d p =
        affine.leftCols<2>() * Eigen::Vector2d(points[i][0], points[i][1]) + affine.col(2);
    mapped[i] = {p.x(), p.y()};
  }
  return mapped;
}

void validate_landmarks(const Landmarks& points, const std::string& what) {
  if (points.size() != size_t(kLandmarkCount)) {
    fail(what + ": expected " + std::to_string(kLandmarkCount) + " landmarks, got " +
         std::to_string(points.size()));
  }
  for (const Point2& p : points) {
    if (!std::isfinite(p[0]) || !std::isfinite(p[1])) fail(what + ": landmark is not finite");
  }
}

Landmarks to_training_frame(const Landmarks& points) {
  double min_x = points[0][0], max_x = min_x, min_y = points[0][1], max_y = min_y;
  for (const Point2& p : points) {
    min_x = std::min(min_x, p[0]);
    max_x = std::max(max_x, p[0]);
    min_y = std::min(min_y, p[1]);
    max_y = std::max(max_y, p[1]);
  }
  const double side = std::max(max_x - min_x, max_y - min_y);
  if (!(side > 0.0)) fail("landmarks are degenerate: all points coincide");
  const double scale = 320.0 / side;
  const double cx = 0.5 * (min_x + max_x), cy = 0.5 * (min_y + max_y);
  Landmarks mapped(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    mapped[i] = {kFrameSize / 2 + scale * (points[i][0] - cx),
                 kFrameSize / 2 + scale * (points[i][1] - cy)};
  }
  return mapped;
}

Eigen::VectorXd to_normalised_vector(const Landmarks& points) {
  Eigen::VectorXd v(2 * points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    v[2 * i] = points[i][0] / (kFrameSize / 2) - 1.0;
    v[2 * i + 1] = points[i][1] / (kFrameSize / 2) - 1.0;
  }
  return v;
}

Landmarks from_normalised_vector(const Eigen::VectorXd& vector) {
  Landmarks points(vector.size() / 2);
  for (size_t i = 0; i < points.size(); ++i) {
    points[i] = {(vector[2 * i] + 1.0) * (kFrameSize / 2),
                 (vector[2 * i + 1] + 1.0) * (kFrameSize / 2)};
  }
  return points;
}

std::vector<LandmarkSample> read_300w_csv(const fs::path& path) {
  std::ifstream in(path);
  if (!in) fail("cannot open landmark file " + path.string());
  std::string line;
  if (!std::getline(in, line)) fail(path.string() + ": empty file");
  const std::vector<std::string> header = split_csv_line(line);
  const auto first = std::find(header.begin(), header.end(), "original_0_x");
  if (first == header.end()) fail(path.string() + ": no original_0_x column (not a 300-W CSV)");
  const size_t offset = size_t(first - header.begin());
  std::vector<LandmarkSample> samples;
  const std::string name = path.filename().string();
  for (int row = 1; std::getline(in, line); ++row) {
    if (line.empty() || line == "\r") continue;
    const std::vector<std::string> fields = split_csv_line(line);
    const std::string where = name + ":" + std::to_string(row);
    if (fields.size() < offset + 2 * kLandmarkCount) fail(where + ": too few columns");
    LandmarkSample sample{where, Landmarks(kLandmarkCount)};
    for (int i = 0; i < kLandmarkCount; ++i) {
      sample.points[i] = {parse_number(fields[offset + 2 * i], where),
                          parse_number(fields[offset + 2 * i + 1], where)};
    }
    samples.push_back(std::move(sample));
  }
  if (samples.empty()) fail(path.string() + ": no landmark rows");
  return samples;
}

LandmarkSample read_points_file(const fs::path& path) {
  std::ifstream in(path);
  if (!in) fail("cannot open landmark file " + path.string());
  LandmarkSample sample{path.filename().string(), {}};
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string x, y;
    if (!(fields >> x)) continue;
    if (!(fields >> y)) fail(path.string() + ": line '" + line + "' is not 'x y'");
    sample.points.push_back({parse_number(x, path.string()), parse_number(y, path.string())});
  }
  validate_landmarks(sample.points, path.string());
  return sample;
}

std::vector<LandmarkSample> read_landmark_source(const fs::path& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    std::vector<fs::path> files;
    for (const auto& entry : fs::directory_iterator(path)) {
      if (entry.is_regular_file() && entry.path().extension() == ".txt") {
        files.push_back(entry.path());
      }
    }
    std::sort(files.begin(), files.end(), natural_less);
    if (files.empty()) fail(path.string() + ": no *.txt landmark files");
    std::vector<LandmarkSample> samples;
    for (const fs::path& file : files) samples.push_back(read_points_file(file));
    return samples;
  }
  if (!fs::is_regular_file(path, ec)) fail("landmark source " + path.string() + " does not exist");
  if (path.extension() == ".csv") return read_300w_csv(path);
  return {read_points_file(path)};
}

std::vector<LandmarkSample> read_landmark_sources(const std::vector<fs::path>& paths,
                                                  std::vector<std::string>* descriptions) {
  std::vector<LandmarkSample> all;
  for (const fs::path& path : paths) {
    std::vector<LandmarkSample> samples = read_landmark_source(path);
    if (descriptions) {
      std::string hash;
      if (fs::is_directory(path)) {
        std::string listing;
        for (const LandmarkSample& s : samples) {
          listing += s.id + " " + core::sha256_file_hex(path / s.id) + "\n";
        }
        hash = core::sha256_hex(listing);
      } else {
        hash = core::sha256_file_hex(path);
      }
      descriptions->push_back(path.string() + ": " + std::to_string(samples.size()) +
                              " sets, sha256 " + hash);
    }
    all.insert(all.end(), std::make_move_iterator(samples.begin()),
               std::make_move_iterator(samples.end()));
  }
  return all;
}

std::vector<fs::path> split_path_list(const std::string& comma_separated) {
  std::vector<fs::path> paths;
  for (const std::string& item : core::split_comma_list(comma_separated)) paths.emplace_back(item);
  return paths;
}

DefaultSources default_landmark_sources() {
  const fs::path root = core::research_data_dir();
  const fs::path csv_dir = root / "landmarks" / "300w";
  const fs::path art_dir = root / "landmarks" / "caricature";
  std::error_code ec;
  if (!fs::is_directory(csv_dir, ec) || !fs::is_directory(art_dir, ec)) {
    fail("no landmark data under " + root.lexically_normal().string() +
         "; pass --photo-landmarks and --art-landmarks (or set PORTRAIT3D_DATA_DIR)");
  }
  DefaultSources sources;
  for (const auto& entry : fs::directory_iterator(csv_dir)) {
    if (entry.path().extension() == ".csv")
      sources.photos.push_back(entry.path().lexically_normal());
  }
  std::sort(sources.photos.begin(), sources.photos.end());
  sources.art.push_back(art_dir.lexically_normal());
  return sources;
}

}  // namespace p3d::translation
