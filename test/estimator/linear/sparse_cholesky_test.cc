// SparseCholesky (CHOLMOD) against a dense reference: solves reproduce a known solution
// under every ordering, the analysis is kept exactly while the pattern holds, a given
// permutation with final LLᵀ yields columns that reproduce P A Pᵀ, and a matrix that is
// not positive definite is refused with the column where it failed.

#include "estimator/linear/sparse_cholesky.h"

#include <numeric>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "test/matrix_compare.h"

namespace csslam {
namespace {

// A sparse symmetric positive definite n x n matrix: a chain (tridiagonal) plus a few
// long-range couplings, diagonally dominant.
Eigen::MatrixXd ChainMatrix(int n, unsigned seed) {
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  Eigen::MatrixXd a = Eigen::MatrixXd::Zero(n, n);
  auto couple = [&](int i, int j) {
    const double v = uniform(random);
    a(i, j) += v;
    a(j, i) += v;
  };
  for (int i = 0; i + 1 < n; ++i) couple(i, i + 1);
  for (int i = 0; i + 7 < n; i += 5) couple(i, i + 7);
  for (int i = 0; i < n; ++i) a(i, i) = 4.0 + uniform(random);
  return a;
}

Eigen::SparseMatrix<double> Upper(const Eigen::MatrixXd& a) {
  const Eigen::SparseMatrix<double> full = a.sparseView();
  Eigen::SparseMatrix<double> upper = full.triangularView<Eigen::Upper>();
  upper.makeCompressed();
  return upper;
}

using Ordering = SparseCholeskyOptions::Ordering;

class SparseCholeskyOrderingTest : public ::testing::TestWithParam<Ordering> {};

TEST_P(SparseCholeskyOrderingTest, SolvesAKnownSystem) {
  const int n = 40;
  const Eigen::MatrixXd a = ChainMatrix(n, 3);
  Eigen::SparseMatrix<double> upper = Upper(a);
  SparseCholeskyOptions options;
  options.ordering = GetParam();
  SparseCholesky cholesky(options);
  std::vector<int> permutation(n);
  std::iota(permutation.rbegin(), permutation.rend(), 0);  // reversed
  const int* given = GetParam() == Ordering::kGiven ? permutation.data() : nullptr;
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&upper}, given), SparseCholesky::Outcome::kOk);
  EXPECT_EQ(cholesky.failed_column(), n);
  const Eigen::MatrixXd x = Eigen::MatrixXd::Random(n, 3);
  const Eigen::MatrixXd solution = cholesky.Solve(a * x);
  EXPECT_LT(RelativeError(solution, x), 1e-12);
  EXPECT_GT(cholesky.Bytes(), 0);
}

INSTANTIATE_TEST_SUITE_P(Orderings, SparseCholeskyOrderingTest,
                         ::testing::Values(Ordering::kAmd, Ordering::kNatural, Ordering::kGiven,
                                           Ordering::kAutomatic));

TEST(SparseCholeskyTest, KeepsTheAnalysisWhileThePatternHolds) {
  const Eigen::MatrixXd a = ChainMatrix(30, 5);
  Eigen::SparseMatrix<double> upper = Upper(a);
  SparseCholesky cholesky;
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&upper}), SparseCholesky::Outcome::kOk);
  EXPECT_EQ(cholesky.analyses(), 1);
  // Same pattern, other values (given apart, as a damped copy is): no new analysis, and
  // the solve is of the new values.
  Eigen::MatrixXd damped = a;
  damped.diagonal().array() += 2.0;
  const Eigen::SparseMatrix<double> damped_upper = Upper(damped);
  ASSERT_EQ(damped_upper.nonZeros(), upper.nonZeros());
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&upper, -1, damped_upper.valuePtr()}),
            SparseCholesky::Outcome::kOk);
  EXPECT_EQ(cholesky.analyses(), 1);
  const Eigen::VectorXd x = Eigen::VectorXd::Random(30);
  EXPECT_LT(RelativeError(cholesky.Solve(damped * x), x), 1e-12);
  // Another pattern: analyzed again.
  Eigen::MatrixXd coupled = a;
  coupled(0, 29) = coupled(29, 0) = 0.5;
  Eigen::SparseMatrix<double> coupled_upper = Upper(coupled);
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&coupled_upper}), SparseCholesky::Outcome::kOk);
  EXPECT_EQ(cholesky.analyses(), 2);
  EXPECT_LT(RelativeError(cholesky.Solve(coupled * x), x), 1e-12);
}

TEST(SparseCholeskyTest, LeadingColumnsAreAMatrixOfTheirOwn) {
  const int n = 30, lead = 18;
  const Eigen::MatrixXd a = ChainMatrix(n, 7);
  Eigen::SparseMatrix<double> upper = Upper(a);
  SparseCholesky cholesky;
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&upper, lead}), SparseCholesky::Outcome::kOk);
  const Eigen::MatrixXd x = Eigen::MatrixXd::Random(lead, 2);
  EXPECT_LT(RelativeError(cholesky.Solve(a.topLeftCorner(lead, lead) * x), x), 1e-12);
}

// Simplicial LLᵀ (final_ll), or CHOLMOD's choice ending as columns (supernodal_if_dense)
// on a sparse chain (simplicial chosen) and a dense matrix (supernodal chosen, then
// converted): the same factor, read column by column.
struct ColumnsCase {
  bool automatic;
  bool dense;
};
class SparseCholeskyColumnsTest : public ::testing::TestWithParam<ColumnsCase> {};

TEST_P(SparseCholeskyColumnsTest, GivenOrderWithFinalLowerColumnsReproducesThePermutedMatrix) {
  const int n = GetParam().dense ? 100 : 25;
  Eigen::MatrixXd a = ChainMatrix(n, 11);
  if (GetParam().dense) {
    const Eigen::MatrixXd random = Eigen::MatrixXd::Random(n, n);
    a = random * random.transpose() + n * Eigen::MatrixXd::Identity(n, n);
  }
  Eigen::SparseMatrix<double> upper = Upper(a);
  SparseCholeskyOptions options;
  options.ordering = Ordering::kGiven;
  options.postorder = false;
  if (GetParam().automatic) {
    options.supernodal_if_dense = true;
  } else {
    options.simplicial = true;
    options.final_ll = true;
  }
  SparseCholesky cholesky(options);
  std::vector<int> permutation(n);
  for (int k = 0; k < n; ++k) permutation[k] = (7 * k) % n;  // 7 coprime to 25 and 100
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&upper}, permutation.data()),
            SparseCholesky::Outcome::kOk);
  // Factored again with the kept pattern: analyzed again only after a supernodal factor
  // (its conversion to columns drops the analysis); the same columns either way.
  ASSERT_EQ(cholesky.AnalyzeAndFactor({&upper}, permutation.data()),
            SparseCholesky::Outcome::kOk);
  EXPECT_EQ(cholesky.analyses(), GetParam().automatic && GetParam().dense ? 2 : 1);
  const SparseCholesky::Columns columns = cholesky.LowerColumns();
  Eigen::MatrixXd l = Eigen::MatrixXd::Zero(n, n);
  for (int j = 0; j < n; ++j) {
    EXPECT_EQ(columns.rows[columns.starts[j]], j) << "diagonal first";
    for (int k = columns.starts[j]; k < columns.starts[j] + columns.counts[j]; ++k) {
      l(columns.rows[k], j) = columns.values[k];
    }
  }
  Eigen::MatrixXd permuted(n, n);
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) permuted(r, c) = a(permutation[r], permutation[c]);
  }
  EXPECT_LT(RelativeError(l * l.transpose(), permuted), 1e-13);
  const Eigen::MatrixXd reference = Eigen::LLT<Eigen::MatrixXd>(permuted).matrixL();
  EXPECT_LT(RelativeError(l, reference), 1e-12);
}

INSTANTIATE_TEST_SUITE_P(SimplicialAndAutomatic, SparseCholeskyColumnsTest,
                         ::testing::Values(ColumnsCase{false, false}, ColumnsCase{false, true},
                                           ColumnsCase{true, false}, ColumnsCase{true, true}));

TEST(SparseCholeskyTest, RefusesAnIndefiniteMatrixNamingTheColumn) {
  const int n = 20;
  Eigen::MatrixXd a = ChainMatrix(n, 13);
  a(12, 12) = -3.0;
  Eigen::SparseMatrix<double> upper = Upper(a);
  SparseCholesky cholesky(SparseCholeskyOptions{Ordering::kNatural, true, false, true});
  EXPECT_EQ(cholesky.AnalyzeAndFactor({&upper}), SparseCholesky::Outcome::kNotPositiveDefinite);
  EXPECT_EQ(cholesky.failed_column(), 12);
}

TEST(SparseCholeskyTest, AmdOrderingIsAPermutationThatCutsFill) {
  // An arrow matrix (every variable coupled to the first): eliminating the hub first
  // fills everything; AMD puts it last.
  const int n = 12;
  Eigen::MatrixXd a = 4.0 * Eigen::MatrixXd::Identity(n, n);
  for (int i = 1; i < n; ++i) a(0, i) = a(i, 0) = 0.1;
  Eigen::SparseMatrix<double> upper = Upper(a);
  SparseCholesky cholesky;
  std::vector<int> permutation(n);
  ASSERT_TRUE(cholesky.AmdOrdering(n, upper.outerIndexPtr(), upper.innerIndexPtr(),
                                   permutation.data()));
  std::vector<int> sorted = permutation;
  std::sort(sorted.begin(), sorted.end());
  for (int k = 0; k < n; ++k) EXPECT_EQ(sorted[k], k);
  EXPECT_EQ(permutation.back(), 0);
}

}  // namespace
}  // namespace csslam
