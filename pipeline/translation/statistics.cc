#include "pipeline/translation/statistics.h"

#include <limits>
#include <random>

#include "proto/error.h"

namespace p3d::translation {
namespace {

Eigen::MatrixXd covariance(const Eigen::MatrixXd& samples, const Eigen::VectorXd& mean) {
  const Eigen::MatrixXd centred = samples.rowwise() - mean.transpose();
  return centred.transpose() * centred / double(std::max<Eigen::Index>(1, samples.rows() - 1));
}

Eigen::MatrixXd symmetric_sqrt(const Eigen::MatrixXd& m) {
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(0.5 * (m + m.transpose()));
  const Eigen::VectorXd roots = solver.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return solver.eigenvectors() * roots.asDiagonal() * solver.eigenvectors().transpose();
}

}  // namespace

Eigen::VectorXd Pca::project(const Eigen::VectorXd& x) const {
  return ((basis.transpose() * (x - mean)).array() / variance.array().sqrt()).matrix();
}

Eigen::VectorXd Pca::reconstruct(const Eigen::VectorXd& coefficients) const {
  return mean + basis * (coefficients.array() * variance.array().sqrt()).matrix();
}

Pca fit_pca(const Eigen::MatrixXd& samples, int components) {
  if (samples.rows() < 2 || components < 1 || components > samples.cols()) {
    throw Error(ErrorCode::kInvalidArgument, "PCA needs at least 2 samples and 1..d components");
  }
  Pca pca;
  pca.mean = samples.colwise().mean().transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(covariance(samples, pca.mean));
  // Eigen sorts ascending; the last columns are the principal directions.
  pca.basis = solver.eigenvectors().rightCols(components).rowwise().reverse();
  pca.variance = solver.eigenvalues().tail(components).reverse().cwiseMax(1e-12);
  const double total = solver.eigenvalues().cwiseMax(0.0).sum();
  pca.explained = total > 0 ? pca.variance.sum() / total : 0.0;
  // A fixed sign per component (largest entry positive) keeps saved models comparable.
  for (int c = 0; c < components; ++c) {
    Eigen::Index arg = 0;
    pca.basis.col(c).cwiseAbs().maxCoeff(&arg);
    if (pca.basis(arg, c) < 0) pca.basis.col(c) *= -1.0;
  }
  return pca;
}

int KMeans::nearest(const Eigen::VectorXd& x) const {
  Eigen::Index best = 0;
  (centroids.rowwise() - x.transpose()).rowwise().squaredNorm().minCoeff(&best);
  return int(best);
}

KMeans fit_kmeans(const Eigen::MatrixXd& samples, int k, uint64_t seed, int restarts) {
  const Eigen::Index n = samples.rows();
  if (k < 1 || k > n) {
    throw Error(ErrorCode::kInvalidArgument,
                "k-means: k = " + std::to_string(k) + " must be in [1, " + std::to_string(n) + "]");
  }
  std::mt19937_64 rng(seed);
  KMeans best;
  double best_inertia = std::numeric_limits<double>::infinity();
  for (int r = 0; r < restarts; ++r) {
    // k-means++: each new centre drawn with probability proportional to squared distance.
    Eigen::MatrixXd centres(k, samples.cols());
    centres.row(0) = samples.row(std::uniform_int_distribution<Eigen::Index>(0, n - 1)(rng));
    Eigen::VectorXd d2 = (samples.rowwise() - centres.row(0)).rowwise().squaredNorm();
    for (int c = 1; c < k; ++c) {
      std::discrete_distribution<Eigen::Index> pick(d2.data(), d2.data() + n);
      centres.row(c) = samples.row(d2.sum() > 0 ? pick(rng) : Eigen::Index(c));
      d2 = d2.cwiseMin((samples.rowwise() - centres.row(c)).rowwise().squaredNorm());
    }
    std::vector<int> label(n, -1);
    double inertia = 0;
    for (int iteration = 0; iteration < 100; ++iteration) {
      KMeans current{centres};
      bool changed = false;
      inertia = 0;
      for (Eigen::Index i = 0; i < n; ++i) {
        const int l = current.nearest(samples.row(i).transpose());
        changed |= l != label[i];
        label[i] = l;
        inertia += (samples.row(i) - centres.row(l)).squaredNorm();
      }
      if (!changed) break;
      Eigen::MatrixXd sums = Eigen::MatrixXd::Zero(k, samples.cols());
      Eigen::VectorXd counts = Eigen::VectorXd::Zero(k);
      for (Eigen::Index i = 0; i < n; ++i) {
        sums.row(label[i]) += samples.row(i);
        counts[label[i]] += 1;
      }
      // An emptied cluster keeps its old centre.
      for (int c = 0; c < k; ++c) {
        if (counts[c] > 0) centres.row(c) = sums.row(c) / counts[c];
      }
    }
    if (inertia < best_inertia) {
      best_inertia = inertia;
      best.centroids = centres;
    }
  }
  return best;
}

double ledoit_wolf_intensity(const Eigen::MatrixXd& samples) {
  const Eigen::Index n = samples.rows(), d = samples.cols();
  const Eigen::MatrixXd x = samples.rowwise() - samples.colwise().mean();
  const Eigen::MatrixXd s = x.transpose() * x / double(n);
  const double mu = s.trace() / double(d);
  const double delta2 = (s - mu * Eigen::MatrixXd::Identity(d, d)).squaredNorm();
  if (!(delta2 > 0)) return 1.0;
  double beta2 = 0;
  for (Eigen::Index k = 0; k < n; ++k) {
    beta2 += (x.row(k).transpose() * x.row(k) - s).squaredNorm();
  }
  beta2 /= double(n) * double(n);
  return std::min(beta2, delta2) / delta2;
}

double frechet_distance(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b, bool shrink) {
  if (a.rows() < 2 || b.rows() < 2 || a.cols() != b.cols()) {
    throw Error(ErrorCode::kInvalidArgument,
                "Frechet distance needs two sets of at least 2 samples of equal dimension");
  }
  const Eigen::VectorXd mu_a = a.colwise().mean().transpose();
  const Eigen::VectorXd mu_b = b.colwise().mean().transpose();
  const auto estimate = [shrink](const Eigen::MatrixXd& samples, const Eigen::VectorXd& mean) {
    const Eigen::MatrixXd s = covariance(samples, mean);
    if (!shrink) return s;
    const double rho = ledoit_wolf_intensity(samples);
    const double mu = s.trace() / double(s.rows());
    return Eigen::MatrixXd((1.0 - rho) * s +
                           rho * mu * Eigen::MatrixXd::Identity(s.rows(), s.cols()));
  };
  const Eigen::MatrixXd s_a = estimate(a, mu_a), s_b = estimate(b, mu_b);
  const Eigen::MatrixXd root_a = symmetric_sqrt(s_a);
  const Eigen::MatrixXd cross = symmetric_sqrt(root_a * s_b * root_a);
  return (mu_a - mu_b).squaredNorm() + (s_a + s_b - 2.0 * cross).trace();
}

}  // namespace p3d::translation
