// The Schur complement read off a Cholesky factor's trailing block against the
// definition, H_kk − H_ke H_ee⁻¹ H_ek with H_ee⁻¹ applied by an LU solve (an
// independent route), on random positive-definite systems.

#include <random>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <gtest/gtest.h>

#include "estimator/linear/schur_complement.h"

namespace csslam {
namespace {

Eigen::MatrixXd RandomPositiveDefinite(int n, std::mt19937* rng) {
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(*rng);
  return a * a.transpose() + 0.1 * Eigen::MatrixXd::Identity(n, n);
}

TEST(SchurComplementTest, TrailingFactorProductIsTheDefinitionsSchurComplement) {
  std::mt19937 rng(7);
  for (const auto [ne, nk] : {std::pair{1, 1}, std::pair{5, 3}, std::pair{20, 12}}) {
    const Eigen::MatrixXd h = RandomPositiveDefinite(ne + nk, &rng);
    const Eigen::MatrixXd factor = h.llt().matrixL();
    // The whole factor's bottom-right corner, upper triangle included (it is read as
    // lower only): a copy of H's upper part there must not matter.
    Eigen::MatrixXd trailing = factor.bottomRightCorner(nk, nk);
    trailing.triangularView<Eigen::StrictlyUpper>() =
        h.bottomRightCorner(nk, nk).triangularView<Eigen::StrictlyUpper>();
    const Eigen::MatrixXd product = TrailingFactorProduct(trailing);
    const Eigen::MatrixXd expected =
        h.bottomRightCorner(nk, nk) -
        h.bottomLeftCorner(nk, ne) *
            h.topLeftCorner(ne, ne).fullPivLu().solve(h.topRightCorner(ne, nk));
    EXPECT_LT((product - expected).cwiseAbs().maxCoeff(), 1e-10 * h.cwiseAbs().maxCoeff())
        << ne << " eliminated, " << nk << " kept";
    EXPECT_EQ(product, product.transpose());
  }
}

}  // namespace
}  // namespace csslam
