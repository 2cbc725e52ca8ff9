#include "pipeline/geometry/unseen_side.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "proto/error.h"

namespace p3d::geometry {
namespace {

// A face-like strip in the head frame: x in [-1, 1] (the midline at x = 0.25), y down, the sides
// receding (z grows with x^2, away from a viewer looking along +z). Point (r, c) mirrors (r,
// n-1-c).
constexpr int kSide = 9;

render::Mesh strip() {
  render::Mesh m;
  m.vertices.resize(kSide * kSide, 3);
  m.uv.resize(kSide * kSide, 2);
  for (int r = 0; r < kSide; ++r) {
    for (int c = 0; c < kSide; ++c) {
      const double x = 2.0 * c / (kSide - 1) - 1, y = 2.0 * r / (kSide - 1) - 1;
      m.vertices.row(r * kSide + c) << x + 0.25, y, 0.9 * x * x;
      m.uv.row(r * kSide + c) << c / (kSide - 1.0), r / (kSide - 1.0);
    }
  }
  m.faces.resize(2 * (kSide - 1) * (kSide - 1), 3);
  int f = 0;
  for (int r = 0; r + 1 < kSide; ++r) {
    for (int c = 0; c + 1 < kSide; ++c) {
      const int a = r * kSide + c;
      m.faces.row(f++) << a, a + kSide, a + 1;
      m.faces.row(f++) << a + 1, a + kSide, a + kSide + 1;
    }
  }
  return m;
}

std::vector<int> strip_mirror() {
  std::vector<int> mirror(kSide * kSide);
  for (int r = 0; r < kSide; ++r) {
    for (int c = 0; c < kSide; ++c) mirror[r * kSide + c] = r * kSide + (kSide - 1 - c);
  }
  return mirror;
}

// The head turned by `deg` about the vertical axis through its midline, as a photo sees it.
render::Mesh turned(const render::Mesh& head, double deg) {
  const double a = deg * M_PI / 180, c = std::cos(a), s = std::sin(a);
  render::Mesh out = head;
  for (Eigen::Index i = 0; i < head.vertices.rows(); ++i) {
    const double x = head.vertices(i, 0) - 0.25, z = head.vertices(i, 2);
    out.vertices(i, 0) = c * x + s * z + 0.25;
    out.vertices(i, 2) = -s * x + c * z;
  }
  return out;
}

TEST(FillUnseenSide, TheSideATurnedPhotoHardlySeesTakesTheSeenSidesShape) {
  const render::Mesh head = strip();
  const render::Mesh photo = turned(head, 45);
  // The photo sees the side right of the midline squarely and the left one hardly (its normals
  // turn away, to +z), where the face mesh's guess of the depth is flattened.
  const render::Vertices normals = render::vertex_normals(photo);
  ASSERT_GT(normals(4 * kSide, 2), 0.0);
  ASSERT_LT(normals(4 * kSide + kSide - 1, 2), -0.5);
  render::Vertices guessed = head.vertices;
  for (int r = 0; r < kSide; ++r) {
    for (int c = 0; c < kSide / 2; ++c) guessed(r * kSide + c, 2) *= 0.3;
  }
  const render::Vertices filled = fill_unseen_side(photo, guessed, strip_mirror());
  for (int r = 0; r < kSide; ++r) {
    const int far = r * kSide, near = r * kSide + kSide - 1;
    // The outermost unseen column gets the seen side's depth back (0.9, guessed 0.27) ...
    EXPECT_NEAR(filled(far, 2), head.vertices(far, 2), 0.1) << "row " << r;
    EXPECT_NEAR(filled(far, 0), head.vertices(far, 0), 1e-9);
    // ... and the seen side is left as the photo shows it.
    EXPECT_DOUBLE_EQ(filled(near, 2), guessed(near, 2));
  }
}

TEST(FillUnseenSide, AFrontalPhotoKeepsTheFacesOwnAsymmetry) {
  // One side sits 0.1 lower (one eye, one cheek lower than the other): a frontal photo sees both
  // sides alike, so neither takes the other's shape.
  render::Vertices own = strip().vertices;
  for (int r = 0; r < kSide; ++r) {
    for (int c = kSide / 2 + 1; c < kSide; ++c) own(r * kSide + c, 1) += 0.1;
  }
  render::Mesh photo = strip();
  photo.vertices = own;
  const render::Vertices filled = fill_unseen_side(photo, own, strip_mirror());
  EXPECT_LT((filled - own).cwiseAbs().maxCoeff(), 1e-3);
  EXPECT_THROW(fill_unseen_side(photo, own.topRows(3), strip_mirror()), Error);
}

}  // namespace
}  // namespace p3d::geometry
