// CondensedCore (the device's frozen core model) against an independent dense
// computation: its Schur complement onto a few kept variables equals MarginalizeDense
// over the same factors and prior, in SE(2) and SE(3), away from the optimum (so the
// linear term is exercised).

#include "estimator/core_condensation.h"

#include <algorithm>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "estimator/marginalization.h"
#include "factors/pose_manifolds.h"

namespace csslam {
namespace {

double RelativeDifference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).norm() / std::max(b.norm(), 1e-300);
}

class CoreCondensationTest : public ::testing::TestWithParam<bool> {};

TEST_P(CoreCondensationTest, SchurComplementMatchesTheDenseReference) {
  const bool se3 = GetParam();
  PoseGraph graph;
  if (se3) {
    Grid3dOptions options;
    options.poses = 40;
    options.grid_size = 3;
    options.loop_closure_probability = 0.8;
    graph = GenerateGrid3d(options);
  } else {
    ManhattanOptions options;
    options.poses = 60;
    options.grid_size = 4;
    options.loop_closure_probability = 0.7;
    graph = GenerateManhattan(options);
  }
  GraphProblem problem;
  std::vector<Key> keys;
  for (const auto& [key, vertex] : graph.vertices) {
    problem.AddVariable(key, vertex.type, vertex.value);  // the noisy guesses: b != 0
    keys.push_back(key);
  }
  problem.SetConstant(keys.front(), true);
  std::vector<FactorId> edges;
  for (const Edge& edge : graph.edges) edges.push_back(problem.AddEdge(edge));

  // A positive-definite prior on three poses, linearized at their current values.
  LinearizedMarginal prior;
  int ambient = 0;
  for (const Key key : {keys[1], keys[2], keys[5]}) {
    prior.keys.push_back(key);
    prior.types.push_back(problem.Type(key));
    ambient += AmbientSize(problem.Type(key));
  }
  prior.linearization_point.resize(ambient);
  ambient = 0;
  for (const Key key : prior.keys) {
    const Eigen::VectorXd& value = problem.Value(key);
    prior.linearization_point.segment(ambient, value.size()) = value;
    ambient += static_cast<int>(value.size());
  }
  const int n = 3 * TangentSize(problem.Type(keys[1]));
  std::mt19937 random(7);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(random);
  prior.information = a.transpose() * a + Eigen::MatrixXd::Identity(n, n);
  prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
  std::vector<FactorId> all = edges;
  all.push_back(problem.AddFactor(MakeMarginalCost(prior, 1e-14), prior.keys));

  CondensedCore core;
  ASSERT_TRUE(core.Build(problem, keys, edges, {&prior}).ok());
  const std::vector<Key> keep = {keys[3], keys[20], keys.back()};
  std::vector<Key> eliminate;
  for (const Key key : keys) {
    if (key != keys.front() && std::find(keep.begin(), keep.end(), key) == keep.end()) {
      eliminate.push_back(key);
    }
  }
  LinearizedMarginal condensed, reference;
  ASSERT_TRUE(core.Marginal(keep, &condensed).ok());
  ASSERT_TRUE(MarginalizeDense(problem, all, eliminate, keep, &reference).ok());
  EXPECT_EQ(condensed.keys, reference.keys);
  EXPECT_LT(RelativeDifference(condensed.information, reference.information), 1e-9);
  EXPECT_LT(RelativeDifference(condensed.gradient, reference.gradient), 1e-9);
  EXPECT_LT(RelativeDifference(condensed.linearization_point, reference.linearization_point),
            1e-15);
  EXPECT_GT(reference.gradient.norm(), 1e-6);  // away from the optimum

  // The factorized model grown in two steps (covariance columns and the block-inverse
  // update) gives the same marginal as the elimination and the dense reference.
  CondensedCore factorized;
  ASSERT_TRUE(factorized.Build(problem, keys, edges, {&prior}).ok());
  ASSERT_TRUE(factorized.Factorize().ok());
  ASSERT_TRUE(factorized.factorized());
  ASSERT_TRUE(factorized.Keep({keep[0]}).ok());
  ASSERT_TRUE(factorized.Keep({keep[0], keep[1], keep[2], keys.front()}).ok());  // kept/constant skipped
  const LinearizedMarginal& grown = factorized.kept();
  EXPECT_EQ(grown.keys, reference.keys);
  EXPECT_LT(RelativeDifference(grown.information, reference.information), 1e-9);
  EXPECT_LT(RelativeDifference(grown.gradient, reference.gradient), 1e-9);
  EXPECT_LT(RelativeDifference(grown.linearization_point, reference.linearization_point),
            1e-15);
}

// Relinearizing a factorized core (conditional mean by one solve with the whole
// model's factor) moves the eliminated variables where the elimination's
// relinearization moves them, and leaves the same marginal on the same T.
TEST_P(CoreCondensationTest, FactorizedRelinearizationMatchesTheElimination) {
  const bool se3 = GetParam();
  PoseGraph graph;
  if (se3) {
    Grid3dOptions options;
    options.poses = 30;
    options.grid_size = 3;
    graph = GenerateGrid3d(options);
  } else {
    ManhattanOptions options;
    options.poses = 40;
    options.grid_size = 4;
    graph = GenerateManhattan(options);
  }
  GraphProblem a, b;
  std::vector<Key> keys;
  std::vector<FactorId> edges_a, edges_b;
  for (const auto& [key, vertex] : graph.vertices) {
    a.AddVariable(key, vertex.type, vertex.value);
    b.AddVariable(key, vertex.type, vertex.value);
    keys.push_back(key);
  }
  a.SetConstant(keys.front(), true);
  b.SetConstant(keys.front(), true);
  for (const Edge& edge : graph.edges) {
    edges_a.push_back(a.AddEdge(edge));
    edges_b.push_back(b.AddEdge(edge));
  }
  const std::vector<Key> keep = {keys[7], keys.back()};
  CondensedCore eliminated, factorized;
  ASSERT_TRUE(eliminated.Build(a, keys, edges_a, {}).ok());
  LinearizedMarginal marginal;
  ASSERT_TRUE(eliminated.Marginal(keep, &marginal).ok());
  ASSERT_TRUE(factorized.Build(b, keys, edges_b, {}).ok());
  ASSERT_TRUE(factorized.Factorize().ok());
  ASSERT_TRUE(factorized.Keep(keep).ok());
  // Move the kept variables a little, as a solve would.
  for (GraphProblem* problem : {&a, &b}) {
    for (const Key key : keep) {
      const VariableType type = problem->Type(key);
      Eigen::VectorXd step = Eigen::VectorXd::Constant(TangentSize(type), 0.01);
      Eigen::VectorXd value(AmbientSize(type));
      ManifoldPlus(type, problem->Value(key).data(), step.data(), value.data());
      problem->SetValue(key, value);
    }
  }
  ASSERT_TRUE(eliminated.Relinearize(&a).ok());
  ASSERT_TRUE(factorized.Relinearize(&b).ok());
  for (const Key key : keys) {
    EXPECT_LT((a.Value(key) - b.Value(key)).norm(), 1e-9) << "variable " << key;
  }
  ASSERT_TRUE(eliminated.Marginal(keep, &marginal).ok());
  EXPECT_EQ(factorized.kept().keys, marginal.keys);
  EXPECT_LT(RelativeDifference(factorized.kept().information, marginal.information), 1e-9);
  EXPECT_LT(RelativeDifference(factorized.kept().gradient, marginal.gradient), 1e-8);
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, CoreCondensationTest, ::testing::Bool());

}  // namespace
}  // namespace csslam
