// BlockCholesky (sparse part by CHOLMOD, dense trailing block by its Schur complement)
// against a dense LLᵀ of the same matrix: the same solution with the trailing block
// dense or not, whatever the coupling between the parts (none, a few columns, all),
// with values given apart from the pattern (a damped copy); an indefinite trailing
// block is refused.

#include "estimator/linear/block_cholesky.h"

#include <random>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "test/matrix_compare.h"

namespace csslam {
namespace {

Eigen::SparseMatrix<double> Upper(const Eigen::MatrixXd& a) {
  const Eigen::SparseMatrix<double> full = a.sparseView();
  Eigen::SparseMatrix<double> upper = full.triangularView<Eigen::Upper>();
  upper.makeCompressed();
  return upper;
}

// [S chain | D dense]: S a tridiagonal chain of ns, D a dense block of nd, coupled by
// `coupled` of D's columns to a few of S's rows.
Eigen::MatrixXd ArrowMatrix(int ns, int nd, int coupled, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  const int n = ns + nd;
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i + 1 < ns; ++i) a(i, i + 1) = a(i + 1, i) = uniform(random);
  Eigen::MatrixXd m(nd, nd);
  for (int i = 0; i < m.size(); ++i) m.data()[i] = uniform(random);
  a.bottomRightCorner(nd, nd) = m * m.transpose() + nd * Eigen::MatrixXd::Identity(nd, nd);
  for (int k = 0; k < coupled; ++k) {
    const int col = ns + (3 * k) % nd, row = (5 * k + 1) % ns;
    a(row, col) = a(col, row) = 0.5 * uniform(random);
  }
  for (int i = 0; i < ns; ++i) a(i, i) = 4.0;
  return a;
}

struct Case {
  int ns, nd, coupled, min_dense;
};

class BlockCholeskyTest : public ::testing::TestWithParam<Case> {};

TEST_P(BlockCholeskyTest, SolvesAsADenseCholesky) {
  const Case c = GetParam();
  const Eigen::MatrixXd a = ArrowMatrix(c.ns, c.nd, c.coupled, 17 + c.coupled);
  Eigen::SparseMatrix<double> upper = Upper(a);
  BlockCholesky cholesky;
  cholesky.Analyze(upper, c.ns, c.min_dense);
  const bool dense = c.min_dense > 0 && c.nd >= c.min_dense;
  EXPECT_EQ(cholesky.dense_dimension(), dense ? c.nd : 0);
  // A damped copy's values on the same pattern.
  Eigen::MatrixXd damped = a;
  damped.diagonal().array() += 0.25;
  const Eigen::SparseMatrix<double> damped_upper = Upper(damped);
  ASSERT_EQ(damped_upper.nonZeros(), upper.nonZeros());
  ASSERT_TRUE(cholesky.Factor(upper, damped_upper.valuePtr()));
  const Eigen::VectorXd x = Eigen::VectorXd::Random(c.ns + c.nd);
  Eigen::VectorXd solution;
  ASSERT_TRUE(cholesky.Solve(damped * x, &solution));
  EXPECT_LT(RelativeError(solution, x), 1e-12);
  const Eigen::VectorXd reference = Eigen::LLT<Eigen::MatrixXd>(damped).solve(damped * x);
  EXPECT_LT(RelativeError(solution, reference), 1e-12);
  // Refactored with the matrix's own values: the analysis is kept.
  ASSERT_TRUE(cholesky.Factor(upper, upper.valuePtr()));
  ASSERT_TRUE(cholesky.Solve(a * x, &solution));
  EXPECT_LT(RelativeError(solution, x), 1e-12);
  EXPECT_EQ(cholesky.analyses(), c.ns > 0 ? 1 : 0);
}

INSTANTIATE_TEST_SUITE_P(Layouts, BlockCholeskyTest,
                         ::testing::Values(Case{30, 12, 0, 4},    // parts apart
                                           Case{30, 12, 5, 4},    // a few columns coupled
                                           Case{30, 12, 40, 4},   // all coupled
                                           Case{30, 12, 5, 20},   // D too small: all sparse
                                           Case{30, 12, 5, 0},    // never dense
                                           Case{0, 12, 0, 4}));   // D only

TEST(BlockCholeskyTest, RefusesAnIndefiniteDenseBlock) {
  Eigen::MatrixXd a = ArrowMatrix(20, 8, 3, 5);
  a.bottomRightCorner(8, 8) *= -1.0;
  Eigen::SparseMatrix<double> upper = Upper(a);
  BlockCholesky cholesky;
  cholesky.Analyze(upper, 20, 4);
  EXPECT_FALSE(cholesky.Factor(upper, upper.valuePtr()));
}

}  // namespace
}  // namespace csslam
