#include "pipeline/translation/statistics.h"

#include <gtest/gtest.h>

#include <random>

namespace p3d::translation {
namespace {

Eigen::MatrixXd gaussian(int n, int d, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd m(n, d);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < d; ++j) m(i, j) = normal(rng);
  }
  return m;
}

TEST(Pca, RoundTripsDataInsideTheSubspaceAndWhitens) {
  // 300 samples on a 32-dimensional subspace of R^136.
  const Eigen::MatrixXd latent = gaussian(300, 32, 1);
  const Eigen::MatrixXd mixing = gaussian(32, 136, 2);
  Eigen::MatrixXd data = latent * mixing;
  data.rowwise() += Eigen::RowVectorXd::Constant(136, 0.7);
  const Pca pca = fit_pca(data, 32);
  EXPECT_NEAR(pca.explained, 1.0, 1e-9);
  Eigen::MatrixXd coefficients(300, 32);
  for (int i = 0; i < 300; ++i) {
    const Eigen::VectorXd x = data.row(i).transpose();
    coefficients.row(i) = pca.project(x).transpose();
    EXPECT_LT((pca.reconstruct(pca.project(x)) - x).norm(), 1e-8 * (1 + x.norm()));
  }
  const Eigen::RowVectorXd mean = coefficients.colwise().mean();
  const Eigen::MatrixXd centred = coefficients.rowwise() - mean;
  const Eigen::MatrixXd cov = centred.transpose() * centred / 299.0;
  EXPECT_LT((cov - Eigen::MatrixXd::Identity(32, 32)).cwiseAbs().maxCoeff(), 1e-8);
  EXPECT_LT(mean.cwiseAbs().maxCoeff(), 1e-9);
}

TEST(KMeans, FindsSeparatedClustersDeterministically) {
  Eigen::MatrixXd data = gaussian(90, 4, 3) * 0.1;
  for (int i = 0; i < 90; ++i) data(i, 0) += 10.0 * (i % 3);
  const KMeans a = fit_kmeans(data, 3, 11), b = fit_kmeans(data, 3, 11);
  EXPECT_EQ(a.centroids, b.centroids);
  for (int i = 0; i < 90; ++i) {
    for (int j = 0; j < 90; ++j) {
      EXPECT_EQ(a.nearest(data.row(i).transpose()) == a.nearest(data.row(j).transpose()),
                i % 3 == j % 3);
    }
  }
}

TEST(FrechetDistance, IsZeroForASetWithItselfAndGrowsWithAShift) {
  const Eigen::MatrixXd a = gaussian(400, 32, 4);
  EXPECT_NEAR(frechet_distance(a, a), 0.0, 1e-6);
  Eigen::MatrixXd shifted = a;
  shifted.col(0).array() += 2.0;
  EXPECT_NEAR(frechet_distance(a, shifted), 4.0, 1e-6);  // covariances equal: |shift|^2
  Eigen::MatrixXd further = a;
  further.col(0).array() += 3.0;
  EXPECT_GT(frechet_distance(a, further), frechet_distance(a, shifted));
  // Doubling a set: S_b = 4 S_a, so the trace term is tr(S_a), the mean term |mu_a|^2.
  const Eigen::MatrixXd scaled = 2.0 * a;
  const Eigen::RowVectorXd mean = a.colwise().mean();
  const Eigen::MatrixXd centred = a.rowwise() - mean;
  const double expected = (centred.transpose() * centred / 399.0).trace() + mean.squaredNorm();
  EXPECT_NEAR(frechet_distance(a, scaled), expected, 1e-6 * expected);
}

TEST(FrechetDistance, ShrinkageHelpsWhenSamplesAreFewerThanDimensions) {
  // Isotropic truth: few samples need strong shrinkage; many anisotropic ones need almost none.
  EXPECT_GT(ledoit_wolf_intensity(gaussian(10, 32, 5)), 0.5);
  Eigen::MatrixXd anisotropic = gaussian(2000, 8, 6);
  anisotropic.col(0) *= 10.0;
  EXPECT_LT(ledoit_wolf_intensity(anisotropic), 0.05);
  // Two 10-sample draws of the same distribution: shrinkage brings them much closer.
  const Eigen::MatrixXd a = gaussian(10, 32, 7), b = gaussian(10, 32, 8);
  EXPECT_LT(frechet_distance(a, b, true), 0.5 * frechet_distance(a, b));
  EXPECT_NEAR(frechet_distance(a, a, true), 0.0, 1e-6);
}

}  // namespace
}  // namespace p3d::translation
