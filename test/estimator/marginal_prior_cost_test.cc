// A LinearizedMarginal as a prior factor (estimator/marginal_prior_cost.h) on SE(2)
// and SE(3): as a Ceres residual, exact Jacobians (central differences) and a cost
// that is ½δᵀΛδ + gᵀδ + c in the manifold's tangent coordinates, minimized at the
// marginal's mean; as a marginal, its normal equations (AddNormalEquations: JᵀΛJ,
// Jᵀ(Λδ + g), no square root) equal those of its square-root residual (JᵀJ, Jᵀr) away
// from x̄, fixed blocks left out; MakeMarginalCost holds the projected marginal and
// c = ½‖r₀‖², and none when that square root overflows.

#include "estimator/marginal_prior_cost.h"

#include <cmath>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "estimator/graph_problem.h"
#include "estimator/linear/normal_equations.h"
#include "estimator/marginalization.h"
#include "factors/pose_manifolds.h"
#include "test/numeric_jacobian.h"
#include "test/random_pose.h"

namespace csslam {
namespace {

// A marginal over `num_blocks` blocks with information of rank `rank` (<= tangent) and
// a gradient in its range.
LinearizedMarginal MakeMarginal(VariableType type, int num_blocks, int rank, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  LinearizedMarginal m;
  const int tangent = num_blocks * TangentSize(type);
  m.linearization_point.resize(num_blocks * AmbientSize(type));
  for (int b = 0; b < num_blocks; ++b) {
    m.keys.push_back(10 + b);
    m.types.push_back(type);
    m.linearization_point.segment(b * AmbientSize(type), AmbientSize(type)) =
        RandomPose(type, &rng);
  }
  const Eigen::MatrixXd a = Eigen::MatrixXd::NullaryExpr(tangent, rank, [&] { return u(rng); });
  m.information = a * a.transpose();
  m.gradient = m.information * Eigen::VectorXd::NullaryExpr(tangent, [&] { return u(rng); });
  return m;
}

// x̄ ⊞ δ, block by block.
Eigen::VectorXd Retract(const LinearizedMarginal& m, const Eigen::VectorXd& delta) {
  Eigen::VectorXd x(m.linearization_point.size());
  for (size_t b = 0, a = 0, t = 0; b < m.types.size(); ++b) {
    ManifoldPlus(m.types[b], m.linearization_point.data() + a, delta.data() + t, x.data() + a);
    a += AmbientSize(m.types[b]);
    t += TangentSize(m.types[b]);
  }
  return x;
}

std::vector<Eigen::VectorXd> Split(const LinearizedMarginal& m, const Eigen::VectorXd& x) {
  std::vector<Eigen::VectorXd> blocks;
  for (size_t b = 0, a = 0; b < m.types.size(); ++b) {
    blocks.push_back(x.segment(a, AmbientSize(m.types[b])));
    a += AmbientSize(m.types[b]);
  }
  return blocks;
}

// c = ½ gᵀΛ⁺g, by a complete orthogonal decomposition.
double Constant(const LinearizedMarginal& m) {
  const Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd> cod(m.information);
  return 0.5 * m.gradient.dot(cod.solve(m.gradient));
}

class MarginalPriorCostTest : public ::testing::TestWithParam<VariableType> {};

TEST_P(MarginalPriorCostTest, ResidualJacobiansMatchNumericDifferentiationAwayFromXBar) {
  const VariableType type = GetParam();
  for (const int rank_deficit : {0, 4}) {
    const LinearizedMarginal m = MakeMarginal(type, 3, 3 * TangentSize(type) - rank_deficit, 21);
    const MarginalPriorCost cost(m, Constant(m));
    EXPECT_EQ(cost.num_residuals(), m.TangentDimension());
    std::mt19937 rng(22);
    std::uniform_real_distribution<double> u(-0.6, 0.6);
    for (int trial = 0; trial < 10; ++trial) {
      const Eigen::VectorXd x =
          Retract(m, Eigen::VectorXd::NullaryExpr(m.TangentDimension(), [&] { return u(rng); }));
      EXPECT_LT(MaxTangentJacobianError(cost, m.types, Split(m, x)), 1e-7)
          << "rank deficit " << rank_deficit;
    }
  }
}

TEST_P(MarginalPriorCostTest, ResidualIsTheMarginalQuadraticPlusItsConstant) {
  const VariableType type = GetParam();
  for (const int rank_deficit : {0, 4}) {
    const LinearizedMarginal m = MakeMarginal(type, 3, 3 * TangentSize(type) - rank_deficit, 23);
    const double c = Constant(m);
    const MarginalPriorCost cost(m, c);
    std::mt19937 rng(24);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    for (int trial = 0; trial < 10; ++trial) {
      const Eigen::VectorXd delta =
          Eigen::VectorXd::NullaryExpr(m.TangentDimension(), [&] { return u(rng); });
      const std::vector<Eigen::VectorXd> blocks = Split(m, Retract(m, delta));
      std::vector<const double*> parameters;
      for (const Eigen::VectorXd& block : blocks) parameters.push_back(block.data());
      Eigen::VectorXd r(cost.num_residuals());
      ASSERT_TRUE(cost.Evaluate(parameters.data(), r.data(), nullptr));
      const double expected = 0.5 * delta.dot(m.information * delta) + m.gradient.dot(delta) + c;
      EXPECT_NEAR(0.5 * r.squaredNorm(), expected, 1e-9 * (1 + std::abs(expected)))
          << "rank deficit " << rank_deficit;
    }
  }
}

// Minimizing the prior alone (Ceres, through the square root) lands on x̄ ⊞ (−Λ⁻¹g).
TEST_P(MarginalPriorCostTest, MinimizerIsTheMarginalMean) {
  const VariableType type = GetParam();
  LinearizedMarginal m = MakeMarginal(type, 2, 2 * TangentSize(type), 25);
  const Eigen::VectorXd mean = -m.information.ldlt().solve(m.gradient);
  const double scale = std::min(1.0, 0.5 / mean.cwiseAbs().maxCoeff());  // inside the chart
  m.gradient *= scale;
  Eigen::VectorXd x = m.linearization_point;
  ceres::Problem problem;
  std::vector<double*> blocks;
  for (int b = 0; b < 2; ++b) {
    double* block = x.data() + b * AmbientSize(type);
    problem.AddParameterBlock(block, AmbientSize(type), MakeManifold(type).release());
    blocks.push_back(block);
  }
  problem.AddResidualBlock(new MarginalPriorCost(m, Constant(m)), nullptr, blocks);
  ceres::Solver::Options options;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  EXPECT_NEAR(summary.final_cost, 0.0, 1e-12);
  const Eigen::VectorXd expected = Retract(m, scale * mean);
  for (int b = 0; b < 2; ++b) {
    Eigen::VectorXd d(TangentSize(type));
    MinusWithJacobian(type, x.data() + b * AmbientSize(type),
                      expected.data() + b * AmbientSize(type), d.data(), nullptr);
    EXPECT_LT(d.norm(), 1e-8) << "block " << b;
  }
}

// The marginal's own terms against those of its square-root residual (FactorLinearizer
// on the same factor, through Ceres' Evaluate), away from x̄, the middle block fixed.
TEST_P(MarginalPriorCostTest, NormalEquationsAreThoseOfTheSquareRootResidual) {
  const VariableType type = GetParam();
  for (const int rank_deficit : {0, 4}) {
    const LinearizedMarginal m = MakeMarginal(type, 3, 3 * TangentSize(type) - rank_deficit, 27);
    std::mt19937 rng(28);
    std::uniform_real_distribution<double> u(-0.4, 0.4);
    const std::vector<Eigen::VectorXd> values = Split(
        m, Retract(m, Eigen::VectorXd::NullaryExpr(m.TangentDimension(), [&] { return u(rng); })));
    GraphProblem problem;
    for (int b = 0; b < 3; ++b) problem.AddVariable(m.keys[b], type, values[b]);
    const FactorId id = problem.AddFactor(new MarginalPriorCost(m, Constant(m)), m.keys);
    const int t = TangentSize(type);
    const TangentPlacement placement = [&](Key key) {
      return key == m.keys[0] ? 0 : key == m.keys[2] ? t : -1;
    };
    Eigen::VectorXd b_marginal = Eigen::VectorXd::Zero(2 * t);
    Eigen::MatrixXd h_marginal = Eigen::MatrixXd::Zero(2 * t, 2 * t);
    ASSERT_TRUE(AddNormalEquations(problem, {id}, placement, &b_marginal,
                                   [&](int row, int col, const Eigen::MatrixXd& block) {
                                     h_marginal.block(row, col, block.rows(), block.cols()) +=
                                         block;
                                   })
                    .ok());
    Eigen::VectorXd b_root = Eigen::VectorXd::Zero(2 * t);
    Eigen::MatrixXd h_root = Eigen::MatrixXd::Zero(2 * t, 2 * t);
    ASSERT_TRUE(AddFactorNormalEquations(
                    problem, {id}, placement, &b_root,
                    [&](int row, int col, const FactorLinearizer::RowMatrix& ja,
                        const FactorLinearizer::RowMatrix& jb) {
                      h_root.block(row, col, ja.cols(), jb.cols()) += ja.transpose() * jb;
                    })
                    .ok());
    const double scale = 1.0 + h_root.cwiseAbs().maxCoeff();
    EXPECT_LT((h_marginal - h_root).cwiseAbs().maxCoeff(), 1e-10 * scale)
        << "rank deficit " << rank_deficit;
    EXPECT_LT((b_marginal - b_root).cwiseAbs().maxCoeff(), 1e-10 * scale)
        << "rank deficit " << rank_deficit;
    EXPECT_GT(h_marginal.norm(), 0.0);
  }
}

// MakeMarginalCost holds the marginal as its square root carries it (the projected
// one: here, a rank-deficient Λ with g off its range, g projected) and c = ½‖r₀‖².
TEST(MakeMarginalCostTest, HoldsTheProjectedMarginalAndItsConstant) {
  LinearizedMarginal m = MakeMarginal(VariableType::kPose2, 3, 5, 29);
  m.gradient += Eigen::VectorXd::Constant(m.TangentDimension(), 0.1);  // partly off the range
  LinearizedMarginal projected;
  const std::unique_ptr<ceres::CostFunction> cost(MakeMarginalCost(m, 1e-10, &projected));
  ASSERT_NE(cost, nullptr);
  const MarginalPriorCost* prior = AsMarginalPrior(cost.get());
  ASSERT_NE(prior, nullptr);
  EXPECT_EQ(prior->marginal().information, projected.information);
  EXPECT_EQ(prior->marginal().gradient, projected.gradient);
  Eigen::MatrixXd r;
  Eigen::VectorXd r0;
  ASSERT_TRUE(SquareRootOfMarginal(m, 1e-10, &r, &r0));
  EXPECT_NEAR(prior->constant(), 0.5 * r0.squaredNorm(), 1e-12 * (1 + prior->constant()));
  EXPECT_NEAR(prior->constant(), Constant(projected), 1e-8 * (1 + prior->constant()));
  EXPECT_GT((projected.gradient - m.gradient).norm(), 1e-3);  // g was projected
}

// Finite entries whose square root overflows (r₀ = L⁻¹g beyond the doubles' range, as a
// corrupt summary can carry): no factor, not one whose cost no solve can evaluate.
TEST(MakeMarginalCostTest, OverflowingSquareRootGivesNoFactor) {
  LinearizedMarginal m = MakeMarginal(VariableType::kPose2, 2, 6, 31);
  m.information = 1e-300 * Eigen::MatrixXd::Identity(6, 6);
  m.gradient = Eigen::VectorXd::Constant(6, 1e200);
  EXPECT_EQ(MakeMarginalCost(m, 1e-10), nullptr);
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, MarginalPriorCostTest,
                         ::testing::Values(VariableType::kPose2, VariableType::kPose3),
                         [](const auto& info) {
                           return std::string(VariableTypeName(info.param));
                         });

}  // namespace
}  // namespace csslam
