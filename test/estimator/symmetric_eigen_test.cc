// SymmetricEigen (LAPACK's dsyevd, or Eigen's solver) on matrices whose spectrum is
// known by construction (Q diag(λ) Qᵀ with a random orthogonal Q, repeated and
// negative eigenvalues included): the eigenvalues ascending and equal to λ, the
// eigenvectors orthonormal and reproducing the matrix; eigenvalues alone the same;
// a matrix that is not finite or not square refused.

#include "estimator/symmetric_eigen.h"

#include <algorithm>
#include <limits>
#include <random>

#include <Eigen/QR>
#include <gtest/gtest.h>

namespace csslam {
namespace {

class SymmetricEigenTest : public ::testing::TestWithParam<int> {};

TEST_P(SymmetricEigenTest, RecoversAKnownSpectrum) {
  const int n = GetParam();
  std::mt19937 random(n);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd g(n, n);
  for (int i = 0; i < g.size(); ++i) g.data()[i] = normal(random);
  const Eigen::MatrixXd q = Eigen::HouseholderQR<Eigen::MatrixXd>(g).householderQ();
  Eigen::VectorXd lambda(n);
  for (int i = 0; i < n; ++i) lambda[i] = (i % 3 == 0) ? 2.0 : 1e-3 * i - 0.5;  // repeats
  Eigen::MatrixXd a = q * lambda.asDiagonal() * q.transpose();
  a = (0.5 * (a + a.transpose())).eval();
  Eigen::VectorXd sorted = lambda;
  std::sort(sorted.data(), sorted.data() + n);

  SymmetricEigen eig;
  ASSERT_TRUE(eig.Compute(a));
  EXPECT_LT((eig.eigenvalues() - sorted).cwiseAbs().maxCoeff(), 1e-12);
  const Eigen::MatrixXd& v = eig.eigenvectors();
  ASSERT_EQ(v.rows(), n);
  ASSERT_EQ(v.cols(), n);
  EXPECT_LT((v.transpose() * v - Eigen::MatrixXd::Identity(n, n)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((v * eig.eigenvalues().asDiagonal() * v.transpose() - a).cwiseAbs().maxCoeff(),
            1e-12);

  SymmetricEigen values_only;
  ASSERT_TRUE(values_only.Compute(a, false));
  EXPECT_EQ(values_only.eigenvectors().size(), 0);
  EXPECT_LT((values_only.eigenvalues() - sorted).cwiseAbs().maxCoeff(), 1e-12);
}

TEST(SymmetricEigenTest, RefusesWhatIsNotFiniteOrSquare) {
  SymmetricEigen eig;
  Eigen::MatrixXd a = Eigen::MatrixXd::Identity(5, 5);
  a(3, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(eig.Compute(a));
  EXPECT_EQ(eig.eigenvalues().size(), 0);
  EXPECT_FALSE(eig.Compute(Eigen::MatrixXd::Identity(4, 5)));
  EXPECT_TRUE(eig.Compute(Eigen::MatrixXd(0, 0)));
}

INSTANTIATE_TEST_SUITE_P(Sizes, SymmetricEigenTest, ::testing::Values(1, 6, 100, 470));

}  // namespace
}  // namespace csslam
