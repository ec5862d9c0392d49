// DenseCholesky (LAPACK's dpotrf, or Eigen's LLT) against independent computations: its
// factor reproduces the matrix (L Lᵀ = A) and matches Eigen's LLT of a copy, its solve
// reproduces a right-hand side whose solution is known, and matrices that are not
// positive definite (indefinite, singular, NaN) are refused.

#include "estimator/linear/dense_cholesky.h"

#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

namespace csslam {
namespace {

// AᵀA + I for an n x n A of standard normal entries.
Eigen::MatrixXd RandomPositiveDefinite(int n, unsigned seed) {
  std::mt19937 random(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(random);
  return a.transpose() * a + Eigen::MatrixXd::Identity(n, n);
}

class DenseCholeskyTest : public ::testing::TestWithParam<int> {};

TEST_P(DenseCholeskyTest, FactorReproducesTheMatrixAndSolvesAKnownSystem) {
  const int n = GetParam();
  const Eigen::MatrixXd a = RandomPositiveDefinite(n, 3 + n);
  Eigen::MatrixXd factored = a;
  factored.triangularView<Eigen::StrictlyUpper>().setConstant(1e300);  // never read
  DenseCholesky cholesky;
  ASSERT_TRUE(cholesky.Factor(&factored));
  const Eigen::MatrixXd l = cholesky.matrixL();
  EXPECT_LT((l * l.transpose() - a).norm(), 1e-12 * a.norm());
  const Eigen::MatrixXd reference = Eigen::LLT<Eigen::MatrixXd>(a).matrixL();
  EXPECT_LT((l - reference).norm(), 1e-12 * reference.norm());
  // x known: b = A x, three columns at once.
  std::mt19937 random(1);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd x(n, 3);
  for (int i = 0; i < x.size(); ++i) x.data()[i] = normal(random);
  Eigen::MatrixXd b = a * x;
  cholesky.SolveInPlace(b);
  EXPECT_LT((b - x).norm(), 1e-10 * x.norm());
  Eigen::VectorXd column = a * x.col(0);  // a vector as the right-hand side
  cholesky.SolveInPlace(column);
  EXPECT_LT((column - x.col(0)).norm(), 1e-10 * x.col(0).norm());
}

TEST_P(DenseCholeskyTest, RefusesWhatIsNotPositiveDefinite) {
  const int n = GetParam();
  DenseCholesky cholesky;
  Eigen::MatrixXd indefinite = RandomPositiveDefinite(n, 5);
  indefinite(n / 2, n / 2) = -1.0;
  EXPECT_FALSE(cholesky.Factor(&indefinite));
  Eigen::MatrixXd singular = Eigen::MatrixXd::Identity(n, n);
  singular(n - 1, n - 1) = 0.0;
  EXPECT_FALSE(cholesky.Factor(&singular));
  Eigen::MatrixXd not_finite = RandomPositiveDefinite(n, 7);
  not_finite(n - 1, 0) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(cholesky.Factor(&not_finite));
  Eigen::MatrixXd empty(0, 0);
  EXPECT_TRUE(cholesky.Factor(&empty));
}

// Small, and past the blocked algorithms' block sizes (dpotrf's 64-256, Eigen's 128).
INSTANTIATE_TEST_SUITE_P(Sizes, DenseCholeskyTest, ::testing::Values(1, 7, 170, 460));

}  // namespace
}  // namespace csslam
