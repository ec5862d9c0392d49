// BlockSparseCholesky against a dense LLᵀ of the same matrix (random block graphs whose
// factor fills in, blocks of 3 and 6, values given apart from the pattern), its analysis
// kept for the same pattern, an indefinite matrix and a pattern not of whole blocks
// refused; and BlockCholesky taking the block path for 6 x 6 and 3 x 3 blocks, with and
// without a dense trailing block, to CHOLMOD's solution.

#include "estimator/linear/block_sparse_cholesky.h"

#include <random>
#include <set>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "estimator/linear/block_cholesky.h"
#include "test/matrix_compare.h"

namespace csslam {
namespace {

// A symmetric positive definite matrix of `blocks` B x B blocks on a chain plus
// `extra` random block pairs, and its upper triangle with every block of the block
// pattern stored whole (the window solver's layout), `dense_tail` trailing blocks all
// coupled to each other.
struct BlockMatrix {
  Eigen::MatrixXd dense;
  Eigen::SparseMatrix<double> upper;
};

BlockMatrix RandomBlockMatrix(int blocks, int b, int extra, int dense_tail, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  std::set<std::pair<int, int>> pairs;  // (row, column) block, row < column
  for (int k = 0; k + 1 < blocks; ++k) pairs.insert({k, k + 1});
  std::uniform_int_distribution<int> pick(0, blocks - 1);
  for (int e = 0; e < extra; ++e) {
    const int i = pick(random), j = pick(random);
    if (i != j) pairs.insert({std::min(i, j), std::max(i, j)});
  }
  for (int i = blocks - dense_tail; i < blocks; ++i) {
    for (int j = i + 1; j < blocks; ++j) pairs.insert({i, j});
  }
  const int n = blocks * b;
  // A = Σ over the pairs of JᵀJ of a random 2b x 2b "factor", plus the diagonal.
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  for (const auto& [i, j] : pairs) {
    Eigen::MatrixXd jacobian(b, 2 * b);
    for (int k = 0; k < jacobian.size(); ++k) jacobian.data()[k] = uniform(random);
    const Eigen::MatrixXd gram = jacobian.transpose() * jacobian;
    a.block(i * b, i * b, b, b) += gram.topLeftCorner(b, b);
    a.block(j * b, j * b, b, b) += gram.bottomRightCorner(b, b);
    a.block(i * b, j * b, b, b) += gram.topRightCorner(b, b);
    a.block(j * b, i * b, b, b) += gram.bottomLeftCorner(b, b);
  }
  a.diagonal().array() += 0.5;
  BlockMatrix m;
  m.dense = a;
  std::vector<std::vector<int>> rows(blocks);  // column block → its row blocks
  for (const auto& [i, j] : pairs) rows[j].push_back(i);
  std::vector<Eigen::Triplet<double>> entries;
  for (int j = 0; j < blocks; ++j) {
    rows[j].push_back(j);
    for (const int i : rows[j]) {
      for (int c = 0; c < b; ++c) {
        for (int r = 0; r < (i == j ? c + 1 : b); ++r) {
          entries.emplace_back(i * b + r, j * b + c, a(i * b + r, j * b + c));
        }
      }
    }
  }
  m.upper.resize(n, n);
  m.upper.setFromTriplets(entries.begin(), entries.end());
  m.upper.makeCompressed();
  return m;
}

struct Case {
  int blocks, b, extra;
};

class BlockSparseCholeskyTest : public ::testing::TestWithParam<Case> {};

TEST_P(BlockSparseCholeskyTest, SolvesAsADenseCholesky) {
  const Case c = GetParam();
  const BlockMatrix m = RandomBlockMatrix(c.blocks, c.b, c.extra, 0, 7 + c.extra);
  const int n = c.blocks * c.b;
  BlockSparseCholesky cholesky;
  ASSERT_TRUE(cholesky.Analyze(m.upper, n, c.b));
  // A damped copy's values on the same pattern.
  Eigen::MatrixXd damped = m.dense;
  damped.diagonal().array() += 0.25;
  Eigen::SparseMatrix<double> damped_upper = m.upper;
  for (int col = 0; col < n; ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(damped_upper, col); it; ++it) {
      if (it.row() == col) it.valueRef() += 0.25;
    }
  }
  ASSERT_TRUE(cholesky.Factor(m.upper, damped_upper.valuePtr()));
  const Eigen::MatrixXd x = Eigen::MatrixXd::Random(n, 2);
  Eigen::MatrixXd solution;
  cholesky.Solve(damped * x, &solution);
  const Eigen::MatrixXd reference = Eigen::LLT<Eigen::MatrixXd>(damped).solve(damped * x);
  EXPECT_LT(RelativeError(solution, reference), 1e-11);
  EXPECT_LT(RelativeError(solution, x), 1e-9);
  // The same pattern again: the analysis is kept; its own values.
  ASSERT_TRUE(cholesky.Analyze(m.upper, n, c.b));
  EXPECT_EQ(cholesky.analyses(), 1);
  ASSERT_TRUE(cholesky.Factor(m.upper, m.upper.valuePtr()));
  cholesky.Solve(m.dense * x, &solution);
  EXPECT_LT(RelativeError(solution, x), 1e-9);
  // Right-hand sides that start sparse (the forward solve skips the blocks still zero):
  // unit columns at the first, a middle and the last block, and an all-zero column.
  Eigen::MatrixXd sparse = Eigen::MatrixXd::Zero(n, 4);
  sparse(0, 0) = 1.0;
  sparse((c.blocks / 2) * c.b + 1, 1) = -2.0;
  sparse(n - 1, 2) = 0.5;
  cholesky.Solve(sparse, &solution);
  const Eigen::MatrixXd sparse_reference = Eigen::LLT<Eigen::MatrixXd>(m.dense).solve(sparse);
  EXPECT_LT(RelativeError(solution, sparse_reference), 1e-11);
  EXPECT_EQ(solution.col(3).cwiseAbs().maxCoeff(), 0.0);
  // L's block pattern holds at least A's lower blocks (it fills in with the extra pairs).
  EXPECT_GE(cholesky.lower_blocks(), c.blocks - 1);
}

INSTANTIATE_TEST_SUITE_P(Graphs, BlockSparseCholeskyTest,
                         ::testing::Values(Case{1, 6, 0},     // one block
                                           Case{40, 6, 0},    // a chain: no fill
                                           Case{40, 6, 30},   // loop closures: fill
                                           Case{60, 3, 80},   // SE(2)-sized blocks
                                           Case{25, 6, 300}));  // nearly dense

TEST(BlockSparseCholeskyTest, RefusesAnIndefiniteMatrix) {
  BlockMatrix m = RandomBlockMatrix(20, 6, 10, 0, 3);
  const int n = 120;
  Eigen::SparseMatrix<double> negative = m.upper;
  // Flip the sign of the last diagonal block's entries: not positive definite.
  for (int col = n - 6; col < n; ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(negative, col); it; ++it) {
      if (it.row() >= n - 6) it.valueRef() = -it.value();
    }
  }
  BlockSparseCholesky cholesky;
  ASSERT_TRUE(cholesky.Analyze(m.upper, n, 6));
  EXPECT_FALSE(cholesky.Factor(m.upper, negative.valuePtr()));
  EXPECT_TRUE(cholesky.Factor(m.upper, m.upper.valuePtr()));
}

TEST(BlockSparseCholeskyTest, RefusesAPatternNotOfWholeBlocks) {
  const BlockMatrix m = RandomBlockMatrix(10, 6, 5, 0, 4);
  BlockSparseCholesky cholesky;
  // Blocks of 6 are whole blocks of 3 too.
  EXPECT_TRUE(cholesky.Analyze(m.upper, 60, 3));
  // A scalar pattern (one entry dropped from an off-diagonal block) is not.
  Eigen::MatrixXd dense = m.dense;
  dense(0, 6) = dense(6, 0) = 0.0;
  Eigen::SparseMatrix<double> full = dense.sparseView();
  Eigen::SparseMatrix<double> upper = full.triangularView<Eigen::Upper>();
  upper.makeCompressed();
  EXPECT_FALSE(cholesky.Analyze(upper, 60, 6));
  EXPECT_FALSE(cholesky.analyzed());
  // A size that is not a multiple of the block.
  EXPECT_FALSE(cholesky.Analyze(m.upper, 58, 6));
}

// BlockCholesky with block_size 6 and 3 (SE(3) and SE(2) windows): the block path, the
// same solution as CHOLMOD's, with and without a dense trailing block (its Schur
// complement through the block factor).
TEST(BlockSparseCholeskyTest, BlockCholeskyTakesTheBlockPath) {
  for (const int b : {6, 3}) {
    for (const int tail : {0, 4, 10}) {
      BlockMatrix m = RandomBlockMatrix(30, b, 20, tail, 11 + tail + b);
      const int n = 30 * b, dense_start = n - b * tail;
      const Eigen::VectorXd x = Eigen::VectorXd::Random(n);
      Eigen::VectorXd blocked_solution, cholmod_solution;
      BlockCholesky blocked, cholmod;
      blocked.Analyze(m.upper, dense_start, 24, b);
      cholmod.Analyze(m.upper, dense_start, 24, 0);
      EXPECT_TRUE(blocked.blocked()) << b;
      EXPECT_FALSE(cholmod.blocked());
      // A trailing block below min_dense (24 dimensions) stays in the sparse factor.
      const int dense = b * tail >= 24 ? b * tail : 0;
      EXPECT_EQ(blocked.dense_dimension(), dense) << b << " " << tail;
      ASSERT_TRUE(blocked.Factor(m.upper, m.upper.valuePtr()));
      ASSERT_TRUE(cholmod.Factor(m.upper, m.upper.valuePtr()));
      ASSERT_TRUE(blocked.Solve(m.dense * x, &blocked_solution));
      ASSERT_TRUE(cholmod.Solve(m.dense * x, &cholmod_solution));
      EXPECT_LT(RelativeError(blocked_solution, cholmod_solution), 1e-11) << b << " " << tail;
      EXPECT_LT(RelativeError(blocked_solution, x), 1e-9) << b << " " << tail;
    }
  }
}

}  // namespace
}  // namespace csslam
