#pragma once
// PCA, k-means and the Frechet distance used by training and evaluation. Eigen only.

#include <Eigen/Dense>
#include <cstdint>

namespace p3d::translation {

// Whitened PCA: coefficients = diag(1 / sqrt(variance)) * basis^T * (x - mean).
struct Pca {
  Eigen::VectorXd mean;      // input dimension
  Eigen::MatrixXd basis;     // input dimension x components, orthonormal columns
  Eigen::VectorXd variance;  // per component, descending
  double explained = 0.0;    // fraction of the total variance the components keep

  Eigen::VectorXd project(const Eigen::VectorXd& x) const;
  Eigen::VectorXd reconstruct(const Eigen::VectorXd& coefficients) const;
};

// Fits on the rows of `samples` (n x d). Throws p3d::Error when n < 2 or components > d.
Pca fit_pca(const Eigen::MatrixXd& samples, int components);

struct KMeans {
  Eigen::MatrixXd centroids;  // k x d
  int nearest(const Eigen::VectorXd& x) const;
};

// k-means++ seeding and Lloyd iterations, best of `restarts` by inertia; deterministic for a
// seed. Throws p3d::Error when k < 1 or k > rows.
KMeans fit_kmeans(const Eigen::MatrixXd& samples, int k, uint64_t seed, int restarts = 8);

// Frechet distance between Gaussians fitted to the rows of a and b:
// |mu_a - mu_b|^2 + tr(S_a + S_b - 2 (S_a^1/2 S_b S_a^1/2)^1/2), square roots by symmetric
// eigen-decomposition (negative round-off eigenvalues clamped to 0). `shrink`: each
// covariance is the Ledoit-Wolf (2004) estimate, shrunk towards (tr S / d) I by the
// intensity that minimises its expected error; with fewer samples than dimensions the raw
// sample covariance is rank-deficient and its square-root terms are mostly noise.
double frechet_distance(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, bool shrink = false);

// The Ledoit-Wolf shrinkage intensity in [0, 1] of the rows of `samples`.
double ledoit_wolf_intensity(const Eigen::MatrixXd& samples);

}  // namespace p3d::translation
