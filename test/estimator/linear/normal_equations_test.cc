// The normal equations of factors and priors (estimator/linear/normal_equations.h)
// against central differences of the cost in tangent coordinates, on an SE(3) grid
// away from its optimum with one pose held fixed: the factors' b = Jᵀr and H = JᵀJ,
// a prior's placement at its point, and a prior away from its point (PriorTerm: its
// cost, gradient Jᵀ(Λδ + g) and curvature JᵀΛJ through the Minus map's Jacobian).

#include "estimator/linear/normal_equations.h"

#include <cmath>
#include <memory>
#include <random>
#include <vector>

#include <ceres/cost_function.h>
#include <gtest/gtest.h>

#include "datasets/synthetic.h"
#include "estimator/graph_problem.h"
#include "factors/pose_manifolds.h"
#include "test/prior_at.h"
#include "test/tangent_fixture.h"

namespace csslam {
namespace {

constexpr double kStep = 1e-6;

struct Fixture : TangentFixture {
  Fixture() {
    Grid3dOptions options;
    options.poses = 8;
    options.grid_size = 2;
    const PoseGraph graph = GenerateGrid3d(options);
    for (const auto& [key, vertex] : graph.vertices) {
      problem.AddVariable(key, vertex.type, vertex.value);
      keys.push_back(key);
    }
    problem.SetConstant(keys[0], true);
    for (const Edge& edge : graph.edges) factors.push_back(problem.AddEdge(edge));
    LayOut();
  }
  // Every factor's residual, stacked.
  Eigen::VectorXd Residuals() const {
    std::vector<double> stacked;
    for (const FactorId id : factors) {
      const GraphProblem::FactorView view = problem.ViewFactor(id);
      std::vector<const double*> parameters;
      for (const Key key : *view.keys) parameters.push_back(problem.Value(key).data());
      Eigen::VectorXd r(view.cost->num_residuals());
      EXPECT_TRUE(view.cost->Evaluate(parameters.data(), r.data(), nullptr));
      stacked.insert(stacked.end(), r.data(), r.data() + r.size());
    }
    return Eigen::Map<Eigen::VectorXd>(stacked.data(), static_cast<int>(stacked.size()));
  }
};

TEST(NormalEquationsTest, FactorsGiveJtrAndJtJOfTheStackedResiduals) {
  Fixture f;
  Eigen::VectorXd gradient = Eigen::VectorXd::Zero(f.dimension);
  Eigen::MatrixXd hessian = Eigen::MatrixXd::Zero(f.dimension, f.dimension);
  std::vector<FactorLinearizer::Blocks> jacobians;
  ASSERT_TRUE(AddFactorNormalEquations(
                  f.problem, f.factors, f.Placement(), &gradient,
                  [&](int row, int col, const FactorLinearizer::RowMatrix& ja,
                      const FactorLinearizer::RowMatrix& jb) {
                    hessian.block(row, col, ja.cols(), jb.cols()) += ja.transpose() * jb;
                  },
                  &jacobians)
                  .ok());
  EXPECT_EQ(jacobians.size(), f.factors.size());
  // J by central differences of the stacked residuals in the free tangent coordinates.
  const std::vector<Eigen::VectorXd> base = f.Values();
  const Eigen::VectorXd r = f.Residuals();
  Eigen::MatrixXd j(r.size(), f.dimension);
  for (int c = 0; c < f.dimension; ++c) {
    Eigen::VectorXd epsilon = Eigen::VectorXd::Zero(f.dimension);
    epsilon[c] = kStep;
    f.Set(base, epsilon);
    const Eigen::VectorXd plus = f.Residuals();
    epsilon[c] = -kStep;
    f.Set(base, epsilon);
    j.col(c) = (plus - f.Residuals()) / (2.0 * kStep);
  }
  f.Set(base, Eigen::VectorXd::Zero(f.dimension));
  EXPECT_LT((gradient - j.transpose() * r).norm(), 1e-6 * (1.0 + gradient.norm()));
  const Eigen::MatrixXd reference = j.transpose() * j;
  EXPECT_LT((hessian - reference).norm(), 1e-6 * reference.norm());
  // The kept Jacobians at the same point give the same b.
  Eigen::VectorXd again = Eigen::VectorXd::Zero(f.dimension);
  ASSERT_TRUE(AddFactorGradients(f.problem, f.factors, jacobians, &again).ok());
  EXPECT_EQ(again, gradient);
}

// A dense random prior on the constant pose and two free ones, at the current values.
LinearizedMarginal RandomPrior(const Fixture& f, unsigned seed) {
  LinearizedMarginal prior = PriorAt(f.problem, {f.keys[2], f.keys[0], f.keys[5]});
  int n = 0;
  for (const VariableType type : prior.types) n += TangentSize(type);
  std::mt19937 random(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(random);
  prior.information = a.transpose() * a + Eigen::MatrixXd::Identity(n, n);
  prior.gradient.resize(n);
  for (int i = 0; i < n; ++i) prior.gradient[i] = normal(random);
  return prior;
}

TEST(NormalEquationsTest, APriorAtItsPointIsPlacedAsItIs) {
  Fixture f;
  const LinearizedMarginal prior = RandomPrior(f, 3);
  Eigen::VectorXd gradient = Eigen::VectorXd::Zero(f.dimension);
  Eigen::MatrixXd hessian = Eigen::MatrixXd::Zero(f.dimension, f.dimension);
  AddPriorGradient(prior, f.Placement(), &gradient);
  AddPriorInformation(prior, f.Placement(), [&](int row, int col, const auto& block) {
    hessian.block(row, col, block.rows(), block.cols()) += block;
  });
  // Blocks 0 and 2 of the prior (tangent 0-5 and 12-17) at keys 2 and 5; block 1 fixed.
  const int a = f.offsets[2], b = f.offsets[5];
  EXPECT_EQ(gradient.segment(a, 6), prior.gradient.segment(0, 6));
  EXPECT_EQ(gradient.segment(b, 6), prior.gradient.segment(12, 6));
  EXPECT_EQ(hessian.block(a, b, 6, 6), prior.information.block(0, 12, 6, 6));
  EXPECT_EQ(hessian.block(b, b, 6, 6), prior.information.block(12, 12, 6, 6));
  EXPECT_EQ(hessian.norm(), (Eigen::MatrixXd(2, 2) << prior.information.block(0, 0, 6, 6).norm(),
                             prior.information.block(0, 12, 6, 6).norm(),
                             prior.information.block(12, 0, 6, 6).norm(),
                             prior.information.block(12, 12, 6, 6).norm())
                                .finished()
                                .norm());
}

TEST(NormalEquationsTest, APriorAwayFromItsPointDifferentiatesTheMinusMap) {
  Fixture f;
  const LinearizedMarginal prior = RandomPrior(f, 5);
  // Move the free poses 0.3 rad and 0.3 m in every coordinate away from x̄.
  const std::vector<Eigen::VectorXd> base = f.Values();
  f.Set(base, Eigen::VectorXd::Constant(f.dimension, 0.3));
  const std::vector<Eigen::VectorXd> moved = f.Values();
  std::vector<PriorTerm::PlusJacobian> plus(prior.keys.size());
  for (size_t i = 0; i < prior.keys.size(); ++i) {
    const std::unique_ptr<ceres::Manifold> manifold = MakeManifold(prior.types[i]);
    plus[i].resize(7, 6);
    manifold->PlusJacobian(f.problem.Value(prior.keys[i]).data(), plus[i].data());
  }
  PriorTerm term;
  const double cost = term.Evaluate(
      prior, f.problem, [&](int i) { return i == 1 ? nullptr : &plus[i]; }, true);
  auto prior_cost = [&] {
    Eigen::VectorXd delta(prior.TangentDimension());
    for (size_t i = 0, a = 0, t = 0; i < prior.keys.size(); ++i) {
      MinusWithJacobian(prior.types[i], f.problem.Value(prior.keys[i]).data(),
                        prior.linearization_point.data() + a, delta.data() + t, nullptr);
      a += 7;
      t += 6;
    }
    return 0.5 * delta.dot(prior.information * delta) + prior.gradient.dot(delta);
  };
  EXPECT_NEAR(cost, prior_cost(), 1e-12 * std::abs(cost));
  // Its gradient in the tangent coordinates of the free keys 2 and 5.
  for (const int block : {0, 2}) {
    const int key_index = block == 0 ? 2 : 5;
    Eigen::VectorXd analytic = Eigen::VectorXd::Zero(6);
    term.AddGradient(block, analytic.segment(0, 6));
    for (int c = 0; c < 6; ++c) {
      Eigen::VectorXd epsilon = Eigen::VectorXd::Zero(f.dimension);
      epsilon[f.offsets[key_index] + c] = kStep;
      f.Set(moved, epsilon);
      const double plus_cost = prior_cost();
      epsilon[f.offsets[key_index] + c] = -kStep;
      f.Set(moved, epsilon);
      const double numeric = (plus_cost - prior_cost()) / (2.0 * kStep);
      EXPECT_NEAR(analytic[c], numeric, 1e-5 * (1.0 + std::abs(numeric)));
    }
    f.Set(moved, Eigen::VectorXd::Zero(f.dimension));
  }
  // The curvature is JᵀΛJ, symmetric across the pair.
  const PriorTerm::Block cross = term.Curvature(0, 2);
  const PriorTerm::Block transposed = term.Curvature(2, 0);
  EXPECT_LT((Eigen::MatrixXd(cross) - Eigen::MatrixXd(transposed).transpose()).norm(),
            1e-12 * Eigen::MatrixXd(cross).norm());
}

}  // namespace
}  // namespace csslam
