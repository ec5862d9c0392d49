// The dense linear prior r = R (x ⊟ x̄) + r₀ on both manifolds: exact Jacobians, and
// a quadratic that is exactly ½ δᵀΛδ + gᵀδ in the manifold's tangent coordinates.

#include <memory>
#include <random>
#include <vector>

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include "factors/linear_prior_cost.h"
#include "factors/pose_manifolds.h"
#include "test/numeric_jacobian.h"
#include "test/random_pose.h"

namespace csslam {
namespace {

struct Fixture {
  std::vector<VariableType> types;
  Eigen::VectorXd x_bar;  // concatenated ambient
  Eigen::MatrixXd lambda;
  Eigen::VectorXd g;
  Eigen::MatrixXd r;
  Eigen::VectorXd r0;
  int tangent = 0;
};

// A prior over `num_blocks` blocks with information of rank `rank` (<= tangent) and a
// gradient in its range; R and r₀ from the eigen-decomposition, as a marginal's are.
Fixture MakeFixture(VariableType type, int num_blocks, int rank, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Fixture f;
  f.types.assign(num_blocks, type);
  f.tangent = num_blocks * TangentSize(type);
  f.x_bar.resize(num_blocks * AmbientSize(type));
  for (int b = 0; b < num_blocks; ++b) {
    f.x_bar.segment(b * AmbientSize(type), AmbientSize(type)) = RandomPose(type, &rng);
  }
  const Eigen::MatrixXd a =
      Eigen::MatrixXd::NullaryExpr(f.tangent, rank, [&] { return u(rng); });
  f.lambda = a * a.transpose();
  f.g = f.lambda * Eigen::VectorXd::NullaryExpr(f.tangent, [&] { return u(rng); });
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(f.lambda);
  const double threshold = 1e-9 * eig.eigenvalues().maxCoeff();
  std::vector<int> kept;
  for (int i = 0; i < f.tangent; ++i) {
    if (eig.eigenvalues()[i] > threshold) kept.push_back(i);
  }
  f.r.resize(kept.size(), f.tangent);
  f.r0.resize(kept.size());
  for (size_t k = 0; k < kept.size(); ++k) {
    const double s = std::sqrt(eig.eigenvalues()[kept[k]]);
    const Eigen::VectorXd v = eig.eigenvectors().col(kept[k]);
    f.r.row(k) = s * v.transpose();
    f.r0[k] = v.dot(f.g) / s;
  }
  return f;
}

LinearPriorCost* MakeCost(const Fixture& f) {
  return new LinearPriorCost(f.types, f.x_bar, f.r, f.r0);
}

// x̄ ⊞ δ, block by block.
Eigen::VectorXd Retract(const Fixture& f, const Eigen::VectorXd& delta) {
  Eigen::VectorXd x(f.x_bar.size());
  int a = 0, t = 0;
  for (const VariableType type : f.types) {
    ManifoldPlus(type, f.x_bar.data() + a, delta.data() + t, x.data() + a);
    a += AmbientSize(type);
    t += TangentSize(type);
  }
  return x;
}

std::vector<const double*> Blocks(const Fixture& f, const Eigen::VectorXd& x) {
  std::vector<const double*> blocks;
  int a = 0;
  for (const VariableType type : f.types) {
    blocks.push_back(x.data() + a);
    a += AmbientSize(type);
  }
  return blocks;
}

class LinearPriorCostTest : public ::testing::TestWithParam<VariableType> {};

TEST_P(LinearPriorCostTest, JacobiansMatchNumericDifferentiationAwayFromXBar) {
  const VariableType type = GetParam();
  const Fixture f = MakeFixture(type, 3, 3 * TangentSize(type), 21);
  std::unique_ptr<LinearPriorCost> cost(MakeCost(f));
  std::mt19937 rng(22);
  std::uniform_real_distribution<double> u(-0.6, 0.6);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd x =
        Retract(f, Eigen::VectorXd::NullaryExpr(f.tangent, [&] { return u(rng); }));
    std::vector<Eigen::VectorXd> blocks;
    for (int b = 0; b < 3; ++b) {
      blocks.push_back(x.segment(b * AmbientSize(type), AmbientSize(type)));
    }
    EXPECT_LT(MaxTangentJacobianError(*cost, f.types, blocks), 1e-7);
  }
}

TEST_P(LinearPriorCostTest, CostIsTheMarginalQuadraticInTangentCoordinates) {
  const VariableType type = GetParam();
  for (const int rank_deficit : {0, 4}) {
    const Fixture f = MakeFixture(type, 3, 3 * TangentSize(type) - rank_deficit, 23);
    std::unique_ptr<LinearPriorCost> cost(MakeCost(f));
    std::mt19937 rng(24);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    const double c0 = 0.5 * f.r0.squaredNorm();
    for (int trial = 0; trial < 10; ++trial) {
      const Eigen::VectorXd delta =
          Eigen::VectorXd::NullaryExpr(f.tangent, [&] { return u(rng); });
      const Eigen::VectorXd x = Retract(f, delta);
      Eigen::VectorXd r(cost->num_residuals());
      ASSERT_TRUE(cost->Evaluate(Blocks(f, x).data(), r.data(), nullptr));
      const double expected = 0.5 * delta.dot(f.lambda * delta) + f.g.dot(delta);
      EXPECT_NEAR(0.5 * r.squaredNorm() - c0, expected, 1e-9 * (1 + std::abs(expected)))
          << "rank deficit " << rank_deficit;
    }
  }
}

// Minimizing the prior alone lands exactly on x̄ ⊞ (−Λ⁻¹ g): the marginal's mean.
TEST_P(LinearPriorCostTest, MinimizerIsTheMarginalMean) {
  const VariableType type = GetParam();
  const Fixture f = MakeFixture(type, 2, 2 * TangentSize(type), 25);
  // Keep the step small enough that the quadratic's minimum is inside the chart.
  const Eigen::VectorXd delta_star = -f.lambda.ldlt().solve(f.g);
  const double scale = std::min(1.0, 0.5 / delta_star.cwiseAbs().maxCoeff());
  Fixture scaled = f;
  scaled.g *= scale;
  scaled.r0 *= scale;
  Eigen::VectorXd x = scaled.x_bar;
  ceres::Problem problem;  // owns the manifolds and the cost
  std::vector<double*> blocks;
  for (int b = 0; b < 2; ++b) {
    double* block = x.data() + b * AmbientSize(type);
    problem.AddParameterBlock(block, AmbientSize(type), MakeManifold(type).release());
    blocks.push_back(block);
  }
  problem.AddResidualBlock(MakeCost(scaled), nullptr, blocks);
  ceres::Solver::Options options;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-16;
  options.parameter_tolerance = 1e-16;
  ceres::Solver::Summary summary;
  ceres::Solve(options, &problem, &summary);
  const Eigen::VectorXd expected = Retract(f, scale * delta_star);
  for (int b = 0; b < 2; ++b) {
    Eigen::VectorXd d(TangentSize(type));
    MinusWithJacobian(type, x.data() + b * AmbientSize(type),
                      expected.data() + b * AmbientSize(type), d.data(), nullptr);
    EXPECT_LT(d.norm(), 1e-8) << "block " << b;
  }
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, LinearPriorCostTest,
                         ::testing::Values(VariableType::kPose2, VariableType::kPose3),
                         [](const auto& info) {
                           return std::string(VariableTypeName(info.param));
                         });

}  // namespace
}  // namespace csslam
