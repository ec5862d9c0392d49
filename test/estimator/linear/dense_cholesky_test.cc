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

// FactorTrailing: a matrix whose leading block is that of one factored before gets the
// factor of a whole factorization, from the leading block's old factor; a trailing block
// that is not positive definite is refused.
TEST_P(DenseCholeskyTest, FactorTrailingReusesTheLeadingBlocksFactor) {
  const int n = GetParam();
  for (const int f : {0, n / 3, n - 1, n}) {
    const Eigen::MatrixXd a = RandomPositiveDefinite(n, 11 + n);
    // Another matrix with a's leading block: Sᵀ a S + [0 0; 0 I], S = diag(I, Y), so
    // that its coupling and trailing blocks differ.
    Eigen::MatrixXd s = Eigen::MatrixXd::Identity(n, n);
    s.bottomRightCorner(n - f, n - f) += 0.3 * RandomPositiveDefinite(n - f, 13 + n) / n;
    Eigen::MatrixXd b = s.transpose() * a * s;
    b.bottomRightCorner(n - f, n - f) += Eigen::MatrixXd::Identity(n - f, n - f);
    Eigen::MatrixXd factored = a;
    DenseCholesky cholesky;
    ASSERT_TRUE(cholesky.Factor(&factored));
    // The new matrix's rows below the leading block over the old factor.
    factored.bottomRows(n - f) = b.bottomRows(n - f);
    factored.topRightCorner(f, n - f).setConstant(1e300);  // never read
    ASSERT_TRUE(cholesky.FactorTrailing(&factored, f)) << f;
    const Eigen::MatrixXd l = cholesky.matrixL();
    const Eigen::MatrixXd reference = Eigen::LLT<Eigen::MatrixXd>(b).matrixL();
    EXPECT_LT((l - reference).norm(), 1e-11 * reference.norm()) << f;
    EXPECT_LT((l * l.transpose() - b).norm(), 1e-12 * b.norm()) << f;
    if (f == n) continue;
    Eigen::MatrixXd indefinite = a;
    ASSERT_TRUE(cholesky.Factor(&indefinite));
    indefinite.bottomRows(n - f) = a.bottomRows(n - f);
    indefinite(n - 1, n - 1) = -1.0;
    EXPECT_FALSE(cholesky.FactorTrailing(&indefinite, f)) << f;
  }
}

// Small, and past the blocked algorithms' block sizes (dpotrf's 64-256, Eigen's 128).
INSTANTIATE_TEST_SUITE_P(Sizes, DenseCholeskyTest, ::testing::Values(1, 7, 170, 460));

}  // namespace
}  // namespace csslam
