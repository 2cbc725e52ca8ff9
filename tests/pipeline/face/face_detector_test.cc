#include "pipeline/face/face_detector.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numeric>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "pipeline/core/image_io.h"
#include "proto/error.h"

namespace p3d::face {
namespace {

namespace fs = std::filesystem;

const fs::path kPhotos = fs::path(P3D_SOURCE_DIR) / ".deps" / "test-photos";
const char* const kPhotoNames[] = {"grace_hopper.jpg", "astronaut.png", "messi5.jpg"};

cv::Mat photo(const std::string& name) {
  const fs::path path = kPhotos / name;
  if (!fs::exists(path)) {
    ADD_FAILURE() << path << " is missing: run deploy/install_test_data.sh";
    return {};
  }
  return core::read_image_file(path, name);
}

const FaceAnalyzer& analyzer() {
  // The test runs from the build tree: point it at the assets set-up installed, unless told.
  setenv("PORTRAIT3D_ASSETS_DIR", P3D_SOURCE_DIR "/assets", 0);
  return *FaceAnalyzer::shared();
}

double mean_y(const Landmarks68& points, int first, int last) {
  double sum = 0;
  for (int i = first; i <= last; ++i) sum += points[i][1];
  return sum / (last - first + 1);
}

TEST(FaceDetector, FindsFaceOnPhotosWithLandmarksInsideTheBox) {
  for (const char* name : kPhotoNames) {
    SCOPED_TRACE(name);
    const cv::Mat image = photo(name);
    ASSERT_FALSE(image.empty());
    const FaceResult result = analyzer().analyze(image);
    const Face& face = result.face;
    EXPECT_GE(result.faces_found, 1);
    EXPECT_EQ(face.detector, "blazeface+facemesh+dlib68");
    ASSERT_EQ(face.landmarks68.size(), 68u);
    ASSERT_EQ(face.mesh468.size(), 468u);
    // dlib's box runs from the brows to the chin: allow a margin for jaw and chin points.
    const double mx = 0.2 * face.box.width, my = 0.2 * face.box.height;
    for (const auto& p : face.landmarks68) {
      EXPECT_GT(p[0], face.box.x - mx);
      EXPECT_LT(p[0], face.box.x + face.box.width + mx);
      EXPECT_GT(p[1], face.box.y - my);
      EXPECT_LT(p[1], face.box.y + face.box.height + my);
    }
    const double eyes = mean_y(face.landmarks68, 36, 47);
    const double mouth = mean_y(face.landmarks68, 48, 67);
    const double nose = mean_y(face.landmarks68, 27, 35);
    EXPECT_LT(eyes, nose);
    EXPECT_LT(nose, mouth);
    EXPECT_LT(face.landmarks68[36][0], face.landmarks68[45][0]);  // image-left eye first
  }
}

TEST(FaceDetector, MeshAgreesWithDlibLandmarks) {
  for (const char* name : kPhotoNames) {
    SCOPED_TRACE(name);
    const cv::Mat image = photo(name);
    ASSERT_FALSE(image.empty());
    const FaceResult result = analyzer().analyze(image);
    const Landmarks68 from_mesh = analyzer().mesh_to_landmarks68(result.face.mesh468);
    EXPECT_LT(normalised_mean_error(from_mesh, result.face.landmarks68), 0.10);
    // The artwork path alone (BlazeFace box, mesh) lands on the same face.
    FaceOptions blaze;
    blaze.method = Method::kBlazeface;
    const FaceResult other = analyzer().analyze(image, blaze);
    EXPECT_EQ(other.face.detector, "blazeface+facemesh");
    EXPECT_LT(normalised_mean_error(other.face.landmarks68, result.face.landmarks68), 0.10);
    // z shares the pixel scale of x and y: a face is about as deep as it is wide / 2.
    double z0 = 1e9, z1 = -1e9, x0 = 1e9, x1 = -1e9;
    for (const auto& p : result.face.mesh468) {
      z0 = std::min(z0, p[2]), z1 = std::max(z1, p[2]), x0 = std::min(x0, p[0]),
      x1 = std::max(x1, p[0]);
    }
    EXPECT_GT(z1 - z0, 0.2 * (x1 - x0));
    EXPECT_LT(z1 - z0, 1.5 * (x1 - x0));
  }
}

TEST(FaceDetector, MeshFollowsARotatedFace) {
  const cv::Mat image = photo("grace_hopper.jpg");
  ASSERT_FALSE(image.empty());
  const Landmarks68 upright = analyzer().analyze(image).face.landmarks68;
  const cv::Point2f centre(image.cols / 2.0f, image.rows / 2.0f);
  const cv::Mat rotation = cv::getRotationMatrix2D(centre, 25.0, 1.0);
  cv::Mat rotated;
  cv::warpAffine(image, rotated, rotation, image.size(), cv::INTER_LINEAR, cv::BORDER_REPLICATE);
  FaceOptions blaze;
  blaze.method = Method::kBlazeface;
  const Landmarks68 found = analyzer().analyze(rotated, blaze).face.landmarks68;
  Landmarks68 expected;
  for (const auto& p : upright) {
    const cv::Matx23d m(rotation);
    expected.push_back(
        {m(0, 0) * p[0] + m(0, 1) * p[1] + m(0, 2), m(1, 0) * p[0] + m(1, 1) * p[1] + m(1, 2)});
  }
  EXPECT_LT(normalised_mean_error(found, expected), 0.10);
}

TEST(FaceDetector, NoFaceOnBlankOrNoiseNamesTheImage) {
  cv::Mat blank(300, 300, CV_8UC3, cv::Scalar(128, 128, 128));
  cv::Mat noise(300, 300, CV_8UC3);
  cv::RNG rng(7);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  for (const cv::Mat& image : {blank, noise}) {
    FaceOptions options;
    options.label = "style image";
    try {
      analyzer().analyze(image, options);
      ADD_FAILURE() << "expected no_face";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kNoFace);
      EXPECT_NE(std::string(e.what()).find("style image"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("landmarks"), std::string::npos) << e.what();
    }
  }
}

TEST(FaceDetector, SuppliedLandmarksPassThrough) {
  const cv::Mat image = photo("grace_hopper.jpg");
  ASSERT_FALSE(image.empty());
  Landmarks68 supplied = analyzer().analyze(image).face.landmarks68;
  for (auto& p : supplied) p[0] += 3.25;  // not what any detector returns
  FaceOptions options;
  options.landmarks = supplied;
  const FaceResult result = analyzer().analyze(image, options);
  EXPECT_EQ(result.face.detector, "supplied");
  EXPECT_EQ(result.face.landmarks68, supplied);
  ASSERT_EQ(result.face.mesh468.size(), 468u);
  EXPECT_LT(normalised_mean_error(analyzer().mesh_to_landmarks68(result.face.mesh468), supplied),
            0.10);
  // Supplied landmarks work where no detector finds a face.
  cv::Mat blank(image.size(), CV_8UC3, cv::Scalar::all(200));
  EXPECT_EQ(analyzer().analyze(blank, options).face.landmarks68, supplied);
}

TEST(FaceDetector, BoxHintReplacesDetection) {
  const cv::Mat image = photo("grace_hopper.jpg");
  ASSERT_FALSE(image.empty());
  FaceOptions options;
  options.method = Method::kDlib;
  const FaceResult detected = analyzer().analyze(image, options);
  options.box = detected.face.box;
  const FaceResult hinted = analyzer().analyze(image, options);
  EXPECT_EQ(hinted.face.detector, "box_hint+dlib68");
  EXPECT_LT(normalised_mean_error(hinted.face.landmarks68, detected.face.landmarks68), 0.01);
}

TEST(FaceDetector, RejectsBadSuppliedData) {
  const cv::Mat image(200, 200, CV_8UC3, cv::Scalar::all(0));
  FaceOptions options;
  options.landmarks = Landmarks68(67, {10.0, 10.0});
  EXPECT_THROW(analyzer().analyze(image, options), Error);
  Landmarks68 far(68, {100.0, 100.0});
  far[36] = {90, 100};
  far[45] = {110, 100};
  far[10] = {5000, 10};
  options.landmarks = far;
  try {
    analyzer().analyze(image, options);
    ADD_FAILURE() << "expected invalid_argument";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("point 10"), std::string::npos) << e.what();
  }
  options.landmarks.reset();
  options.box = FaceBox{500, 500, 50, 50};
  EXPECT_THROW(analyzer().analyze(image, options), Error);
}

TEST(FaceDetector, NormalisedMeanErrorAndLandmarkFiles) {
  Landmarks68 a(68);
  for (int i = 0; i < 68; ++i) a[i] = {double(i), 2.0 * i};
  a[36] = {0, 0};
  a[45] = {10, 0};
  Landmarks68 b = a;
  for (auto& p : b) p[1] += 1.0;  // every point 1 px off, eye distance 10 px
  EXPECT_NEAR(normalised_mean_error(b, a), 0.1, 1e-12);
  b[3] = {a[3][0] + 5.0, a[3][1]};  // one jaw point 5 px off: the jaw's mean moves, the rest not
  EXPECT_NEAR(normalised_mean_error(b, a, 0, 17), (16 * 1.0 + 5.0) / 17 / 10, 1e-12);
  EXPECT_NEAR(normalised_mean_error(b, a, 17, 68), 0.1, 1e-12);
  EXPECT_THROW(normalised_mean_error(b, a, 17, 17), Error);

  const fs::path file = fs::temp_directory_path() / "p3d_face_test_landmarks.txt";
  {
    std::ofstream out(file);
    for (const auto& p : b) out << p[0] << " " << p[1] << "\n";
  }
  EXPECT_EQ(read_landmarks_txt(file.string()), b);
  {
    std::ofstream out(file);
    out << "1 2\n3 x\n";
  }
  EXPECT_THROW(read_landmarks_txt(file.string()), Error);
  fs::remove(file);
}

TEST(FaceDetector, CanonicalMeshIsConsistent) {
  const CanonicalMesh& mesh = analyzer().canonical();
  EXPECT_EQ(mesh.uv.size(), 468u);
  EXPECT_GT(mesh.triangles.size(), 800u);
  EXPECT_EQ(mesh.vtx68[30], 4);  // nose tip
  for (const auto& uv : mesh.uv) {
    EXPECT_GE(uv[0], 0.0);
    EXPECT_LE(uv[0], 1.0);
  }
}

// The research copy of the astronaut photo makes dlib's HOG fire on the mission patch on her
// chest, a larger box than her face; the default path asks BlazeFace first, which finds her face.
TEST(FaceDetector, FaceLikePrintIsNotTakenForTheFace) {
  const fs::path image = fs::path(P3D_SOURCE_DIR) / ".." / "shared" / "data" / "images" /
                         "content" / "astronaut_eileen_collins.jpg";
  if (!fs::exists(image)) GTEST_SKIP() << "no research data at " << image;
  FaceOptions options;
  options.with_mesh = false;
  const cv::Mat bgr = core::read_image_file(image, "astronaut");
  options.method = Method::kDlib;
  const FaceResult dlib_only = analyzer().analyze(bgr, options);
  EXPECT_GT(dlib_only.face.box.y, 250.0) << "dlib alone no longer picks the patch";
  options.method = Method::kAuto;
  const FaceResult result = analyzer().analyze(bgr, options);
  EXPECT_EQ(result.face.detector, "blazeface+facemesh+dlib68");
  EXPECT_LT(result.face.box.y + result.face.box.height, 200.0);  // the face, above the suit
  EXPECT_LT(mean_y(result.face.landmarks68, 36, 47), 160.0);     // her eyes
}

// On the research caricatures when present: a face on every one, and the mean error stays at
// what was measured (9.56%; the 8% target is not met, see eval-detection).
TEST(FaceDetector, CaricatureErrorDoesNotRegress) {
  const fs::path dir =
      fs::path(P3D_SOURCE_DIR) / ".." / "shared" / "data" / "landmarks" / "caricature";
  if (!fs::exists(dir / "1.jpg")) GTEST_SKIP() << "no research data at " << dir;
  double sum = 0;
  int n = 0;
  for (int i = 1; i <= 35; ++i) {
    const fs::path image = dir / (std::to_string(i) + ".jpg");
    if (!fs::exists(image)) continue;
    const Landmarks68 truth = read_landmarks_txt((dir / (std::to_string(i) + ".txt")).string());
    FaceOptions options;
    options.with_mesh = false;
    const FaceResult result =
        analyzer().analyze(core::read_image_file(image, image.filename().string()), options);
    sum += normalised_mean_error(result.face.landmarks68, truth);
    ++n;
  }
  ASSERT_GT(n, 0);
  EXPECT_EQ(n, 35);
  EXPECT_LE(sum / n, 0.10);
}

Landmarks68 affine_moved(const Landmarks68& points, const cv::Matx23d& m) {
  Landmarks68 out;
  for (const auto& p : points) {
    out.push_back(
        {m(0, 0) * p[0] + m(0, 1) * p[1] + m(0, 2), m(1, 0) * p[0] + m(1, 1) * p[1] + m(1, 2)});
  }
  return out;
}

// Started from a stretched, sheared and shifted copy of dlib's points on a photo, the
// refinement warps the image by that distortion's inverse and finds the face again.
TEST(FaceDetector, RefinementUndoesADistortedStart) {
  const cv::Mat image = photo("grace_hopper.jpg");
  ASSERT_FALSE(image.empty());
  FaceOptions options;
  options.method = Method::kDlib;
  options.with_mesh = false;
  const Landmarks68 dlib_points = analyzer().analyze(image, options).face.landmarks68;
  double cx = 0, cy = 0;
  for (const auto& p : dlib_points) cx += p[0] / 68, cy += p[1] / 68;
  // About the face centre: x 0.9, y 1.2, some shear, 12 px right.
  const cv::Matx23d distort(0.9, 0.1, 12 + cx - 0.9 * cx - 0.1 * cy, 0.0, 1.2, cy - 1.2 * cy);
  const Landmarks68 start = affine_moved(dlib_points, distort);
  ASSERT_GT(normalised_mean_error(start, dlib_points), 0.10);
  // dlib from its mean shape in a HOG box and dlib from a warped start differ by about 4%.
  const Landmarks68 refined = analyzer().refine_landmarks(image, start);
  EXPECT_LT(normalised_mean_error(refined, dlib_points), 0.06);
  EXPECT_LT(normalised_mean_error(analyzer().refine_landmarks(image, dlib_points), dlib_points),
            0.06);
  EXPECT_THROW(analyzer().refine_landmarks(image, Landmarks68(67, {1.0, 1.0})), Error);
}

// Faces that fill the frame (the anime close-up) and rough paintings (Van Gogh) are found:
// BlazeFace looks again on a zoomed-out canvas, and its box lies on the face.
TEST(FaceDetector, FindsAFaceOnEveryDevArtwork) {
  const fs::path dir = fs::path(P3D_SOURCE_DIR) / ".." / "shared" / "data" / "images" / "style";
  if (!fs::exists(dir / "anime_16031200.jpg")) GTEST_SKIP() << "no research data at " << dir;
  for (const fs::path& file : core::image_files_in(dir)) {
    SCOPED_TRACE(file.filename().string());
    FaceOptions options;
    options.with_mesh = false;
    const cv::Mat bgr = core::read_image_file(file, file.filename().string());
    const FaceResult result = analyzer().analyze(bgr, options);
    EXPECT_EQ(result.face.detector, "blazeface+facemesh+dlib68");
    const cv::Rect2d image_rect(0, 0, bgr.cols, bgr.rows);
    const cv::Rect2d box(result.face.box.x, result.face.box.y, result.face.box.width,
                         result.face.box.height);
    EXPECT_GT((box & image_rect).area(), 0.8 * box.area());
  }
  const cv::Mat anime = core::read_image_file(dir / "anime_16031200.jpg", "anime");
  const std::vector<Detection> found = analyzer().detect_blazeface(anime);
  ASSERT_FALSE(found.empty());
  // The face spans about x 270-900 of the 1024 px image, the eyes lie near y 500.
  EXPECT_GT(found[0].box.width, 400.0);
  EXPECT_LT(found[0].box.y, 500.0);
  EXPECT_GT(found[0].box.y + found[0].box.height, 500.0);
}

}  // namespace
}  // namespace p3d::face
