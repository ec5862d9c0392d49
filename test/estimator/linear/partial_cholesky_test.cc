// PartialCholesky against a dense LLᵀ of the same matrix (random sparse graphs whose
// factor fills in, a pose-graph-like chain with loop closures); a partial refactorization
// after values changed in a few columns equals a whole one of the new values (and a
// dense reference), recomputing only those columns' paths to the root; an indefinite
// matrix names its row, and a bad pattern is refused.

#include "estimator/linear/partial_cholesky.h"

#include <algorithm>
#include <random>
#include <set>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

namespace csslam {
namespace {

// A symmetric positive definite n x n matrix: a chain plus `extra` random couplings
// (a pose graph's odometry and loop closures), as a dense matrix and its upper triangle.
struct Matrix {
  Eigen::MatrixXd dense;
  Eigen::SparseMatrix<double> upper;
};

Eigen::SparseMatrix<double> UpperOf(const Eigen::MatrixXd& dense,
                                    const std::set<std::pair<int, int>>& pattern) {
  const int n = static_cast<int>(dense.rows());
  std::vector<Eigen::Triplet<double>> triplets;
  for (const auto& [i, j] : pattern) triplets.emplace_back(i, j, dense(i, j));
  for (int j = 0; j < n; ++j) triplets.emplace_back(j, j, dense(j, j));
  Eigen::SparseMatrix<double> upper(n, n);
  upper.setFromTriplets(triplets.begin(), triplets.end());
  upper.makeCompressed();
  return upper;
}

struct Graph {
  int n;
  std::set<std::pair<int, int>> pairs;  // (row, column), row < column
};

Graph RandomGraph(int n, int extra, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  Graph g{n, {}};
  for (int k = 0; k + 1 < n; ++k) g.pairs.insert({k, k + 1});
  for (int e = 0; e < extra; ++e) {
    const int i = pick(random), j = pick(random);
    if (i != j) g.pairs.insert({std::min(i, j), std::max(i, j)});
  }
  return g;
}

// A = Σ over the pairs of a random 2 x 2 Gram block, plus a diagonal.
Matrix RandomValues(const Graph& g, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(g.n, g.n);
  for (const auto& [i, j] : g.pairs) {
    Eigen::Matrix2d jacobian;
    for (int k = 0; k < 4; ++k) jacobian.data()[k] = uniform(random);
    const Eigen::Matrix2d gram = jacobian.transpose() * jacobian;
    a(i, i) += gram(0, 0);
    a(j, j) += gram(1, 1);
    a(i, j) += gram(0, 1);
    a(j, i) += gram(1, 0);
  }
  a.diagonal().array() += 0.3;
  return {a, UpperOf(a, g.pairs)};
}

// Dense L's entries on the sparse factor's pattern and zero elsewhere: compared through
// solves and through L Lᵀ = A.
double SolveError(const PartialCholesky& cholesky, const Eigen::MatrixXd& dense,
                  unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  Eigen::VectorXd b(dense.rows());
  for (int k = 0; k < b.size(); ++k) b[k] = uniform(random);
  Eigen::VectorXd x;
  cholesky.Solve(b, &x);
  const Eigen::VectorXd reference = dense.llt().solve(b);
  return (x - reference).lpNorm<Eigen::Infinity>() / reference.lpNorm<Eigen::Infinity>();
}

// The rows a change at `changed` must recompute: the columns' ancestors, from the tree.
std::set<int> Paths(const std::vector<int>& parent, const std::vector<int>& changed) {
  std::set<int> rows;
  for (int c : changed) {
    for (; c != -1; c = parent[c]) rows.insert(c);
  }
  return rows;
}

TEST(PartialCholeskyTest, FactorMatchesDenseLlt) {
  for (const unsigned seed : {1u, 2u, 3u}) {
    const Graph g = RandomGraph(120, 60, seed);
    const Matrix m = RandomValues(g, seed + 10);
    PartialCholesky cholesky;
    ASSERT_TRUE(cholesky.Analyze(m.upper).ok());
    EXPECT_TRUE(cholesky.Matches(m.upper));
    ASSERT_TRUE(cholesky.Factor(m.upper.valuePtr()));
    EXPECT_EQ(cholesky.failed_row(), 120);
    EXPECT_EQ(cholesky.rows_computed(), 120);
    EXPECT_EQ(cholesky.last_work(), cholesky.full_work());
    EXPECT_GT(cholesky.lower_nonzeros(), static_cast<std::int64_t>(g.pairs.size()));  // fill
    EXPECT_LT(SolveError(cholesky, m.dense, seed), 1e-10);
    // The tree: each column's parent is the first row below the diagonal of L's column,
    // i.e. of the dense factor's column (exact zeros do not occur with random values).
    const Eigen::MatrixXd l = m.dense.llt().matrixL();
    for (int j = 0; j < 120; ++j) {
      int first = -1;
      for (int i = j + 1; i < 120 && first < 0; ++i) {
        if (std::abs(l(i, j)) > 1e-14) first = i;
      }
      EXPECT_EQ(cholesky.parent()[j], first) << "column " << j;
    }
  }
}

TEST(PartialCholeskyTest, RefactorRecomputesOnlyThePathsAndMatchesAWholeFactor) {
  const int n = 200;
  const Graph g = RandomGraph(n, 40, 7);
  const Matrix before = RandomValues(g, 8);
  PartialCholesky partial;
  ASSERT_TRUE(partial.Analyze(before.upper).ok());
  ASSERT_TRUE(partial.Factor(before.upper.valuePtr()));
  // New values in the columns of a few couplings (as relinearized factors would give):
  // the pairs touching columns 150 and 20, and the diagonal of 199.
  Eigen::MatrixXd a = before.dense;
  std::vector<int> changed;
  std::mt19937 random(9);
  std::uniform_real_distribution<double> uniform(0.0, 0.5);
  for (const auto& [i, j] : g.pairs) {
    if (i != 150 && j != 150 && i != 20 && j != 20) continue;
    const double t = uniform(random);  // + t [1 -1; -1 1] keeps A definite
    a(i, i) += t;
    a(j, j) += t;
    a(i, j) -= t;
    a(j, i) -= t;
    changed.push_back(i);
    changed.push_back(j);
  }
  a(199, 199) += 0.7;
  changed.push_back(199);
  const Eigen::SparseMatrix<double> after = UpperOf(a, g.pairs);
  ASSERT_TRUE(partial.Matches(after));
  ASSERT_TRUE(partial.Refactor(after.valuePtr(), changed));
  const std::set<int> paths = Paths(partial.parent(), changed);
  EXPECT_EQ(partial.rows_computed(), static_cast<int>(paths.size()));
  EXPECT_LT(partial.rows_computed(), n);
  EXPECT_LT(partial.last_work(), partial.full_work());
  EXPECT_LT(SolveError(partial, a, 11), 1e-10);
  // Exactly a whole factorization's values (the same operations in the same order).
  PartialCholesky whole;
  ASSERT_TRUE(whole.Analyze(after).ok());
  ASSERT_TRUE(whole.Factor(after.valuePtr()));
  Eigen::VectorXd b = Eigen::VectorXd::LinSpaced(n, -1.0, 1.0), x_partial, x_whole;
  partial.Solve(b, &x_partial);
  whole.Solve(b, &x_whole);
  EXPECT_EQ(x_partial, x_whole);
  // Leaving a changed column out gives a wrong factor: the test can fail.
  PartialCholesky stale;
  ASSERT_TRUE(stale.Analyze(before.upper).ok());
  ASSERT_TRUE(stale.Factor(before.upper.valuePtr()));
  ASSERT_TRUE(stale.Refactor(after.valuePtr(), {199}));
  EXPECT_GT(SolveError(stale, a, 11), 1e-6);
}

TEST(PartialCholeskyTest, RecentColumnsLastHaveShortPaths) {
  // A chain with loop closures among its last 100 columns only: a change at the
  // next-to-last column recomputes it and the last, less than a tenth of the work.
  Graph g = RandomGraph(300, 0, 1);
  std::mt19937 random(3);
  std::uniform_int_distribution<int> pick(200, 299);
  for (int e = 0; e < 150; ++e) {
    const int i = pick(random), j = pick(random);
    if (i != j) g.pairs.insert({std::min(i, j), std::max(i, j)});
  }
  const Matrix m = RandomValues(g, 4);
  PartialCholesky cholesky;
  ASSERT_TRUE(cholesky.Analyze(m.upper).ok());
  ASSERT_TRUE(cholesky.Factor(m.upper.valuePtr()));
  Eigen::MatrixXd a = m.dense;
  a(298, 298) += 1.0;
  const Eigen::SparseMatrix<double> after = UpperOf(a, g.pairs);
  ASSERT_TRUE(cholesky.Refactor(after.valuePtr(), {298}));
  EXPECT_EQ(cholesky.rows_computed(), 2);
  EXPECT_LT(cholesky.last_work() * 10, cholesky.full_work());
  EXPECT_LT(SolveError(cholesky, a, 5), 1e-10);
}

TEST(PartialCholeskyTest, AnIndefiniteMatrixNamesItsRowAndARefactorAfterItIsWhole) {
  const Graph g = RandomGraph(50, 20, 5);
  Matrix m = RandomValues(g, 6);
  Eigen::MatrixXd a = m.dense;
  a(30, 30) = -1.0;
  const Eigen::SparseMatrix<double> bad = UpperOf(a, g.pairs);
  PartialCholesky cholesky;
  ASSERT_TRUE(cholesky.Analyze(bad).ok());
  EXPECT_FALSE(cholesky.Factor(bad.valuePtr()));
  EXPECT_LE(cholesky.failed_row(), 30);
  // After a failure there is nothing to keep: a Refactor factors everything.
  ASSERT_TRUE(cholesky.Refactor(m.upper.valuePtr(), {49}));
  EXPECT_EQ(cholesky.rows_computed(), 50);
  EXPECT_LT(SolveError(cholesky, m.dense, 7), 1e-10);
}

TEST(PartialCholeskyTest, RefusesAPatternThatIsNotAnUpperTriangle) {
  Eigen::SparseMatrix<double> lower(3, 3);
  std::vector<Eigen::Triplet<double>> t = {{0, 0, 2.0}, {1, 0, 1.0}, {1, 1, 2.0}, {2, 2, 2.0}};
  lower.setFromTriplets(t.begin(), t.end());
  lower.makeCompressed();
  PartialCholesky cholesky;
  const Status status = cholesky.Analyze(lower);
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("column 0"), std::string::npos) << status.message();
  Eigen::SparseMatrix<double> no_diagonal(2, 2);
  std::vector<Eigen::Triplet<double>> u = {{0, 0, 2.0}, {0, 1, 1.0}};
  no_diagonal.setFromTriplets(u.begin(), u.end());
  no_diagonal.makeCompressed();
  EXPECT_FALSE(cholesky.Analyze(no_diagonal).ok());
  Eigen::SparseMatrix<double> rectangular(2, 3);
  rectangular.makeCompressed();
  EXPECT_FALSE(cholesky.Analyze(rectangular).ok());
}

}  // namespace
}  // namespace csslam
