#include "pipeline/translation/landmark_data.h"

#include <gtest/gtest.h>

#include <fstream>
#include <random>

#include "pipeline/face/mirror.h"
#include "pipeline/translation/model_files.h"
#include "proto/error.h"
#include "tests/pipeline/translation/synthetic_faces.h"

namespace p3d::translation {
namespace {

namespace fs = std::filesystem;

const fs::path kShared = fs::path(P3D_SOURCE_DIR) / ".." / "shared" / "data" / "landmarks";

// A face-like set: the committed mean face under a random affine map plus noise.
Landmarks random_face(std::mt19937_64& rng) {
  const ModelGeometry model = read_model_geometry(kModelDir / kModelJson);
  std::normal_distribution<double> noise(0.0, 3.0);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  Affine affine;
  affine << 1.3 + u(rng), u(rng), 40 + 100 * u(rng), u(rng), 1.1 + u(rng), -30 + 100 * u(rng);
  Landmarks face = apply_affine(affine, model.mean_face);
  for (Point2& p : face) {
    p[0] += noise(rng);
    p[1] += noise(rng);
  }
  return face;
}

TEST(MirrorTable, IsAnInvolutionAndFlippingTwiceIsIdentity) {
  const auto& table = face::landmark_mirror_table();
  std::vector<int> seen(kLandmarkCount, 0);
  for (int i = 0; i < kLandmarkCount; ++i) {
    EXPECT_EQ(table[table[i]], i) << i;
    ++seen[table[i]];
  }
  for (int count : seen) EXPECT_EQ(count, 1);  // a permutation
  EXPECT_EQ(table[0], 16);
  EXPECT_EQ(table[36], 45);
  EXPECT_EQ(table[48], 54);
  EXPECT_EQ(table[30], 30);
  std::mt19937_64 rng(3);
  const Landmarks face = random_face(rng);
  const Landmarks twice = face::mirror_landmarks(face::mirror_landmarks(face));
  for (int i = 0; i < kLandmarkCount; ++i) {
    EXPECT_EQ(twice[i][0], face[i][0]);
    EXPECT_EQ(twice[i][1], face[i][1]);
  }
  // A flipped face keeps its left eye on the image left: x order of the eye centres holds.
  const auto anchors = anchor_points(face::mirror_landmarks(face));
  EXPECT_LT(anchors[0][0], anchors[1][0]);
}

TEST(Alignment, MapsTheThreeAnchorsExactlyOntoTheMeanFace) {
  const ModelGeometry model = read_model_geometry(kModelDir / kModelJson);
  std::mt19937_64 rng(5);
  for (int trial = 0; trial < 10; ++trial) {
    const Landmarks face = random_face(rng);
    Affine transform;
    const Landmarks aligned = model.align(face, &transform);
    const auto anchors = anchor_points(aligned);
    for (int a = 0; a < 3; ++a) {
      EXPECT_NEAR(anchors[a][0], model.anchors[a][0], 1e-9);
      EXPECT_NEAR(anchors[a][1], model.anchors[a][1], 1e-9);
    }
    const Landmarks back = apply_affine(invert_affine(transform), aligned);
    for (int i = 0; i < kLandmarkCount; ++i) EXPECT_NEAR(back[i][0], face[i][0], 1e-9);
  }
}

TEST(Alignment, RejectsCollinearAnchors) {
  Landmarks line(kLandmarkCount);
  for (int i = 0; i < kLandmarkCount; ++i) line[i] = {double(i), 2.0 * i};
  std::array<Point2, 3> target{Point2{0, 0}, Point2{1, 0}, Point2{0, 1}};
  EXPECT_THROW(alignment_transform(line, target), Error);
}

TEST(LandmarkFiles, ReadsThe300wCsvAndPointsFiles) {
  const fs::path dir = fs::temp_directory_path() / "p3d_translation_files";
  fs::create_directories(dir);
  {
    std::ofstream csv(dir / "faces.csv");
    csv << "image_name,scale,center_w,center_h";
    for (int i = 0; i < kLandmarkCount; ++i)
      csv << ",original_" << i << "_x,original_" << i << "_y";
    csv << "\n";
    for (int row = 0; row < 2; ++row) {
      csv << "img" << row << ".jpg,1.5,100,100";
      for (int i = 0; i < kLandmarkCount; ++i) csv << "," << i + row << "," << 2 * i;
      csv << "\n";
    }
    std::ofstream txt(dir / "7.txt");
    for (int i = 0; i < kLandmarkCount; ++i) txt << 0.5 * i << " " << 3 * i << "\n";
    std::ofstream bad(dir / "bad.txt");
    bad << "1 2\n3 4\n";
  }
  const auto rows = read_300w_csv(dir / "faces.csv");
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[1].id, "faces.csv:2");
  EXPECT_DOUBLE_EQ(rows[1].points[67][0], 68.0);
  EXPECT_DOUBLE_EQ(rows[1].points[67][1], 134.0);
  const LandmarkSample points = read_points_file(dir / "7.txt");
  EXPECT_DOUBLE_EQ(points.points[10][0], 5.0);
  EXPECT_DOUBLE_EQ(points.points[10][1], 30.0);
  EXPECT_THROW(read_points_file(dir / "bad.txt"), Error);
  EXPECT_THROW(read_landmark_source(dir / "missing.csv"), Error);
  fs::remove_all(dir);
}

TEST(LandmarkFiles, ReadsTheSharedDataWhenPresent) {
  if (!fs::is_directory(kShared)) GTEST_SKIP() << "no " << kShared;
  const auto caricatures = read_landmark_source(kShared / "caricature");
  ASSERT_EQ(caricatures.size(), 35u);
  EXPECT_EQ(caricatures[0].id, "1.txt");
  EXPECT_EQ(caricatures[1].id, "2.txt");
  EXPECT_EQ(read_landmark_source(kShared / "300w" / "face_landmarks_300w_valid.csv").size(), 689u);
}

}  // namespace
}  // namespace p3d::translation
