// FloorMarginalOnAllDirections against a dense reference (the whole eigen-decomposition
// of the scaled informed block by Eigen's own solver, every eigenvalue raised, and its
// square root: an independent route) on marginals whose scaled spectrum is known by construction, a few eigenvalues below the
// floor, with and without coordinates the prior does not inform; a spectrum above the
// floor returned unchanged; bad input refused. And SymmetricEigen::ComputeBelow's
// eigenpairs against the known spectrum. And its constant c and MakeMarginalCost's
// factor (which floors on every direction this way) against the same reference.

#include "estimator/eigenvalue_floor.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <gtest/gtest.h>

#include "estimator/marginal_prior_cost.h"
#include "estimator/marginalization.h"
#include "estimator/symmetric_eigen.h"

namespace csslam {
namespace {

// Q diag(λ) Qᵀ with a random orthogonal Q (seeded by n).
Eigen::MatrixXd WithSpectrum(const Eigen::VectorXd& lambda, std::mt19937* random) {
  const int n = static_cast<int>(lambda.size());
  std::normal_distribution<double> normal;
  Eigen::MatrixXd g(n, n);
  for (int i = 0; i < g.size(); ++i) g.data()[i] = normal(*random);
  const Eigen::MatrixXd q = Eigen::HouseholderQR<Eigen::MatrixXd>(g).householderQ();
  const Eigen::MatrixXd a = q * lambda.asDiagonal() * q.transpose();
  return 0.5 * (a + a.transpose());
}

// A marginal on n / 6 SE(3) poses whose information on its informed coordinates has
// `low` eigenvalues in [1e-9, 1e-4], the rest in [0.5, 50], then scaled by mixed units
// (a diagonal D: DAD); with `uninformed`, every sixth coordinate from 3 is left zero.
LinearizedMarginal Marginal(int n, int low, bool uninformed) {
  std::mt19937 random(n + low);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<int> informed;
  for (int i = 0; i < n; ++i) {
    if (!uninformed || i % 6 != 3) informed.push_back(i);
  }
  const int m = static_cast<int>(informed.size());
  Eigen::VectorXd lambda(m);
  for (int i = 0; i < m; ++i) {
    lambda[i] = i < low ? std::pow(10.0, -9.0 + 5.0 * unit(random)) : 0.5 + 49.5 * unit(random);
  }
  Eigen::MatrixXd a = WithSpectrum(lambda, &random);
  Eigen::VectorXd d(m);
  for (int i = 0; i < m; ++i) d[i] = std::pow(10.0, 3.0 * unit(random) - 1.0);
  a = d.asDiagonal() * a * d.asDiagonal();
  LinearizedMarginal marginal;
  for (int i = 0; i < n / 6; ++i) {
    marginal.keys.push_back(i);
    marginal.types.push_back(VariableType::kPose3);
  }
  marginal.linearization_point = Eigen::VectorXd::Zero(7 * (n / 6));
  marginal.information = Eigen::MatrixXd::Zero(n, n);
  for (int b = 0; b < m; ++b) {
    for (int c = 0; c < m; ++c) marginal.information(informed[c], informed[b]) = a(c, b);
  }
  marginal.gradient = Eigen::VectorXd::Random(n);
  return marginal;
}

// The dense reference: on the coordinates I with a diagonal entry above 1e-12 of the
// largest, S = diag(Λ_II)^(-1/2) and Λ̃_II = S Λ_II S = V diag(λ) Vᵀ whole (Eigen's
// solver, not the library's LAPACK one), λ' = max(λ, τ), the square root R_I =
// diag(√λ') Vᵀ S⁻¹, r₀ = diag(√λ')⁻¹ Vᵀ S g_I; `floored` = (R_IᵀR_I, R_Iᵀr₀) on I, zero
// elsewhere, and c = ½‖r₀‖².
void WholeDecompositionFloor(const LinearizedMarginal& marginal, double floor,
                             LinearizedMarginal* floored, double* constant) {
  const int n = marginal.TangentDimension();
  const Eigen::VectorXd diagonal = marginal.information.diagonal();
  const double largest = diagonal.maxCoeff();
  std::vector<int> informed;
  for (int i = 0; i < n; ++i) {
    if (diagonal[i] > 1e-12 * largest) informed.push_back(i);
  }
  const int m = static_cast<int>(informed.size());
  Eigen::VectorXd scale(m), gradient(m);
  Eigen::MatrixXd scaled(m, m);
  for (int a = 0; a < m; ++a) {
    scale[a] = 1.0 / std::sqrt(diagonal[informed[a]]);
    gradient[a] = marginal.gradient[informed[a]];
  }
  for (int b = 0; b < m; ++b) {
    for (int a = 0; a < m; ++a) {
      scaled(a, b) = scale[a] * marginal.information(informed[a], informed[b]) * scale[b];
    }
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(scaled);
  ASSERT_EQ(eig.info(), Eigen::Success);
  const Eigen::VectorXd root = eig.eigenvalues().cwiseMax(floor).cwiseSqrt();
  const Eigen::MatrixXd r =
      root.asDiagonal() * eig.eigenvectors().transpose() * scale.cwiseInverse().asDiagonal();
  const Eigen::VectorXd r0 = root.cwiseInverse().asDiagonal() *
                             (eig.eigenvectors().transpose() * scale.cwiseProduct(gradient));
  const Eigen::MatrixXd information = r.transpose() * r;
  const Eigen::VectorXd projected_gradient = r.transpose() * r0;
  *floored = marginal;
  floored->information.setZero();
  floored->gradient.setZero();
  for (int b = 0; b < m; ++b) {
    floored->gradient[informed[b]] = projected_gradient[b];
    for (int a = 0; a < m; ++a) {
      floored->information(informed[a], informed[b]) =
          0.5 * (information(a, b) + information(b, a));
    }
  }
  *constant = 0.5 * r0.squaredNorm();
}

struct Case {
  int n;
  int low;
  bool uninformed;
};

class EigenvalueFloorTest : public ::testing::TestWithParam<Case> {};

TEST_P(EigenvalueFloorTest, EqualsTheWholeDecompositionsFloor) {
  const Case c = GetParam();
  const LinearizedMarginal marginal = Marginal(c.n, c.low, c.uninformed);
  for (const double floor : {1e-3, 1e-2}) {
    LinearizedMarginal reference;
    double unused;
    ASSERT_NO_FATAL_FAILURE(WholeDecompositionFloor(marginal, floor, &reference, &unused));
    LinearizedMarginal floored;
    ASSERT_TRUE(FloorMarginalOnAllDirections(marginal, floor, &floored));
    EXPECT_EQ(floored.keys, marginal.keys);
    EXPECT_EQ(floored.linearization_point, marginal.linearization_point);
    const double scale = reference.information.cwiseAbs().maxCoeff();
    EXPECT_LT((floored.information - reference.information).cwiseAbs().maxCoeff(),
              1e-10 * scale);
    EXPECT_LT((floored.gradient - reference.gradient).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_EQ(floored.information, floored.information.transpose());
    // The floor moved something when the input had eigenvalues below it.
    if (c.low > 0) {
      EXPECT_GT((floored.information - marginal.information).cwiseAbs().maxCoeff(),
                1e-8 * scale);
    }
    if (c.uninformed) {
      EXPECT_EQ(floored.gradient[3], 0.0);
    }
  }
}

// The constant c = ½ g_Iᵀ Λ'_II⁻¹ g_I against ½‖r₀‖² of the reference's square root,
// and MakeMarginalCost's factor (which takes this route on every direction) against
// the reference's floored marginal.
TEST_P(EigenvalueFloorTest, ConstantAndPriorFactorEqualTheWholeDecompositions) {
  const Case c = GetParam();
  const LinearizedMarginal marginal = Marginal(c.n, c.low, c.uninformed);
  for (const double floor : {1e-3, 1e-2}) {
    LinearizedMarginal reference;
    double expected = -1.0;
    ASSERT_NO_FATAL_FAILURE(WholeDecompositionFloor(marginal, floor, &reference, &expected));
    ASSERT_GT(expected, 0.0);
    LinearizedMarginal floored;
    double constant = -1.0;
    ASSERT_TRUE(FloorMarginalOnAllDirections(marginal, floor, &floored, &constant));
    EXPECT_NEAR(constant, expected, 1e-10 * expected);
    // An independent check of c: c = −min(½δᵀΛ'δ + gᵀδ), at δ = −Λ'⁺g, by a dense
    // pseudo-inverse in Jacobi-scaled units (D = diag(Λ')^(-1/2), 0 where Λ' is zero):
    // δ = Dε, min over ε of ½εᵀ(DΛ'D)ε + (Dg)ᵀε.
    const Eigen::VectorXd d = floored.information.diagonal().unaryExpr(
        [](double x) { return x > 0.0 ? 1.0 / std::sqrt(x) : 0.0; });
    const Eigen::MatrixXd a = d.asDiagonal() * floored.information * d.asDiagonal();
    const Eigen::VectorXd b = d.cwiseProduct(floored.gradient);
    const Eigen::VectorXd minimizer =
        -(a.completeOrthogonalDecomposition().pseudoInverse() * b);
    const double minimum = 0.5 * minimizer.dot(a * minimizer) + b.dot(minimizer);
    EXPECT_NEAR(constant, -minimum, 1e-9 * expected);

    LinearizedMarginal held;
    std::unique_ptr<ceres::CostFunction> cost(
        MakeMarginalCost(marginal, 1e-10, &held, floor, FloorScope::kAllDirections));
    ASSERT_NE(cost, nullptr);
    const MarginalPriorCost* prior = AsMarginalPrior(cost.get());
    ASSERT_NE(prior, nullptr);
    const double scale = reference.information.cwiseAbs().maxCoeff();
    EXPECT_LT((prior->marginal().information - reference.information).cwiseAbs().maxCoeff(),
              1e-10 * scale);
    EXPECT_LT((prior->marginal().gradient - reference.gradient).cwiseAbs().maxCoeff(), 1e-10);
    EXPECT_EQ(held.information, prior->marginal().information);
    EXPECT_NEAR(prior->constant(), expected, 1e-10 * expected);
  }
}

INSTANTIATE_TEST_SUITE_P(Spectra, EigenvalueFloorTest,
                         ::testing::Values(Case{6, 1, false}, Case{60, 4, false},
                                           Case{300, 12, false}, Case{300, 12, true},
                                           Case{120, 0, true}));

TEST(EigenvalueFloorTest, ASpectrumAboveTheFloorIsUnchanged) {
  const LinearizedMarginal marginal = Marginal(120, 0, false);
  LinearizedMarginal floored;
  double constant = -1.0;
  ASSERT_TRUE(FloorMarginalOnAllDirections(marginal, 1e-3, &floored, &constant));
  EXPECT_EQ(floored.information, marginal.information);
  EXPECT_EQ(floored.gradient, marginal.gradient);
  // c = ½ gᵀΛ⁻¹g, against a dense solve.
  const double expected =
      0.5 * marginal.gradient.dot(marginal.information.ldlt().solve(marginal.gradient));
  EXPECT_NEAR(constant, expected, 1e-10 * expected);
}

TEST(EigenvalueFloorTest, RefusesBadInput) {
  LinearizedMarginal marginal = Marginal(60, 4, false);
  LinearizedMarginal floored;
  EXPECT_FALSE(FloorMarginalOnAllDirections(marginal, 0.0, &floored));
  EXPECT_FALSE(FloorMarginalOnAllDirections(marginal, -1e-3, &floored));
  EXPECT_FALSE(
      FloorMarginalOnAllDirections(marginal, std::numeric_limits<double>::infinity(), &floored));
  EXPECT_FALSE(FloorMarginalOnAllDirections(LinearizedMarginal(), 1e-3, &floored));
  LinearizedMarginal nan = marginal;
  nan.information(2, 5) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(FloorMarginalOnAllDirections(nan, 1e-3, &floored));
  LinearizedMarginal uninformative = marginal;
  uninformative.information.setZero();
  EXPECT_FALSE(FloorMarginalOnAllDirections(uninformative, 1e-3, &floored));
  LinearizedMarginal wrong_size = marginal;
  wrong_size.information = Eigen::MatrixXd::Identity(59, 59);
  EXPECT_FALSE(FloorMarginalOnAllDirections(wrong_size, 1e-3, &floored));
  EXPECT_TRUE(floored.empty());  // untouched by the refusals
}

TEST(EigenvalueFloorTest, ComputeBelowFindsThePairsBelowTheBound) {
  std::mt19937 random(7);
  const int n = 200;
  Eigen::VectorXd lambda(n);
  for (int i = 0; i < n; ++i) lambda[i] = i < 5 ? -1.0 + 0.1 * i : 1.0 + i;  // 5 below 0.5
  lambda[7] = 0.51;  // just above the bound
  const Eigen::MatrixXd a = WithSpectrum(lambda, &random);
  SymmetricEigen eig;
  ASSERT_TRUE(eig.ComputeBelow(a, 0.5));
  Eigen::VectorXd sorted = lambda;
  std::sort(sorted.data(), sorted.data() + n);
  ASSERT_EQ(eig.eigenvalues().size(), 5);
  EXPECT_LT((eig.eigenvalues() - sorted.head(5)).cwiseAbs().maxCoeff(), 1e-12);
  const Eigen::MatrixXd& v = eig.eigenvectors();
  ASSERT_EQ(v.rows(), n);
  ASSERT_EQ(v.cols(), 5);
  EXPECT_LT((v.transpose() * v - Eigen::MatrixXd::Identity(5, 5)).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LT((a * v - v * eig.eigenvalues().asDiagonal()).cwiseAbs().maxCoeff(), 1e-11);
  ASSERT_TRUE(eig.ComputeBelow(a, -2.0));
  EXPECT_EQ(eig.eigenvalues().size(), 0);
  EXPECT_EQ(eig.eigenvectors().cols(), 0);
  ASSERT_TRUE(eig.ComputeBelow(a, 1e9));
  EXPECT_EQ(eig.eigenvalues().size(), n);
  EXPECT_FALSE(eig.ComputeBelow(Eigen::MatrixXd::Identity(3, 4), 1.0));
  EXPECT_FALSE(eig.ComputeBelow(a, std::numeric_limits<double>::quiet_NaN()));
}

}  // namespace
}  // namespace csslam
