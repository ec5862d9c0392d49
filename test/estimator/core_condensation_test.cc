// CondensedCore (the device's frozen core model) against an independent dense
// computation: its Schur complement onto a few kept variables equals MarginalizeDense
// over the same factors and prior, in SE(2) and SE(3), away from the optimum (so the
// linear term is exercised).

#include "estimator/core_condensation.h"

#include <algorithm>
#include <map>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "estimator/marginalization.h"
#include "factors/pose_manifolds.h"
#include "test/prior_at.h"

namespace csslam {
namespace {

double RelativeDifference(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return (a - b).norm() / std::max(b.norm(), 1e-300);
}

class CoreCondensationTest : public ::testing::TestWithParam<bool> {};

// A small loop-closing graph: SE(3) (a 3³ grid) or SE(2) (a 4 x 4 Manhattan world).
PoseGraph TestGraph(bool se3, int poses_3d, double loop_closure_3d, int poses_2d,
                    double loop_closure_2d) {
  if (se3) {
    Grid3dOptions options;
    options.poses = poses_3d;
    options.grid_size = 3;
    options.loop_closure_probability = loop_closure_3d;
    return GenerateGrid3d(options);
  }
  ManhattanOptions options;
  options.poses = poses_2d;
  options.grid_size = 4;
  options.loop_closure_probability = loop_closure_2d;
  return GenerateManhattan(options);
}

// `graph` into `problem` at its (noisy) guesses, so that the linear term b != 0, the
// first pose the gauge; its edges' factors. `keys`: the variables in order (set once).
std::vector<FactorId> Load(const PoseGraph& graph, GraphProblem* problem,
                           std::vector<Key>* keys) {
  const bool first = keys->empty();
  for (const auto& [key, vertex] : graph.vertices) {
    problem->AddVariable(key, vertex.type, vertex.value);
    if (first) keys->push_back(key);
  }
  problem->SetConstant(keys->front(), true);
  std::vector<FactorId> edges;
  for (const Edge& edge : graph.edges) edges.push_back(problem->AddEdge(edge));
  return edges;
}

// Moves `keys` by `step` in every tangent coordinate, as a solve would.
void Nudge(GraphProblem* problem, const std::vector<Key>& keys, double step) {
  for (const Key key : keys) {
    const VariableType type = problem->Type(key);
    const Eigen::VectorXd delta = Eigen::VectorXd::Constant(TangentSize(type), step);
    Eigen::VectorXd value(AmbientSize(type));
    ManifoldPlus(type, problem->Value(key).data(), delta.data(), value.data());
    problem->SetValue(key, value);
  }
}

// A positive-definite prior on `keys` (dense, random), linearized at their current
// values, with a random linear term.
LinearizedMarginal RandomPrior(const GraphProblem& problem, const std::vector<Key>& keys,
                               unsigned seed) {
  LinearizedMarginal prior = PriorAt(problem, keys);
  int n = 0;
  for (const VariableType type : prior.types) n += TangentSize(type);
  std::mt19937 random(seed);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(random);
  prior.information = a.transpose() * a + Eigen::MatrixXd::Identity(n, n);
  prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
  return prior;
}

// The keys the dense references eliminate: all but the first and `keep`.
std::vector<Key> EliminatedKeys(const std::vector<Key>& keys, const std::vector<Key>& keep) {
  std::vector<Key> eliminate;
  for (const Key key : keys) {
    if (key != keys.front() && std::find(keep.begin(), keep.end(), key) == keep.end()) {
      eliminate.push_back(key);
    }
  }
  return eliminate;
}

TEST_P(CoreCondensationTest, SchurComplementMatchesTheDenseReference) {
  const PoseGraph graph = TestGraph(GetParam(), 40, 0.8, 60, 0.7);
  GraphProblem problem;
  std::vector<Key> keys;
  const std::vector<FactorId> edges = Load(graph, &problem, &keys);

  // A positive-definite prior on three poses, linearized at their current values.
  const LinearizedMarginal prior = RandomPrior(problem, {keys[1], keys[2], keys[5]}, 7);
  std::vector<FactorId> all = edges;
  all.push_back(problem.AddFactor(MakeMarginalCost(prior, 1e-14), prior.keys));

  CondensedCore core;
  ASSERT_TRUE(core.Build(problem, keys, edges, {&prior}).ok());
  const std::vector<Key> keep = {keys[3], keys[20], keys.back()};
  const std::vector<Key> eliminate = EliminatedKeys(keys, keep);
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
  ASSERT_TRUE(factorized.CondenseOnto({keep[0]}).ok());
  ASSERT_TRUE(factorized.CondenseOnto({keep[0], keep[1], keep[2], keys.front()}).ok());  // kept/constant skipped
  const LinearizedMarginal& grown = factorized.kept();
  EXPECT_EQ(grown.keys, reference.keys);
  EXPECT_LT(RelativeDifference(grown.information, reference.information), 1e-9);
  EXPECT_LT(RelativeDifference(grown.gradient, reference.gradient), 1e-9);
  EXPECT_LT(RelativeDifference(grown.linearization_point, reference.linearization_point),
            1e-15);
}

// Priors on poses spread along an odometry chain cut the rest of the core (S) into
// several connected pieces, which the factorized model factors apart: its marginal and
// linear term (the model's mean, solved piece by piece), and after a relinearization
// the eliminated variables' conditional mean, equal the dense reference's and the
// elimination's.
TEST_P(CoreCondensationTest, PriorsCuttingTheCoreIntoPiecesMatchTheDenseReference) {
  const PoseGraph graph = TestGraph(GetParam(), 40, 0.0, 40, 0.0);
  GraphProblem problem, copy;
  std::vector<Key> keys;
  const std::vector<FactorId> edges = Load(graph, &problem, &keys);
  const std::vector<FactorId> copy_edges = Load(graph, &copy, &keys);
  const LinearizedMarginal first = RandomPrior(problem, {keys[10], keys[30]}, 3);
  const LinearizedMarginal second = RandomPrior(problem, {keys[20], keys[21]}, 4);
  std::vector<FactorId> all = edges;
  for (const LinearizedMarginal* prior : {&first, &second}) {
    all.push_back(problem.AddFactor(MakeMarginalCost(*prior, 1e-14), prior->keys));
  }
  const std::vector<Key> keep = {keys[5], keys[25], keys.back()};
  const std::vector<Key> eliminate = EliminatedKeys(keys, keep);
  LinearizedMarginal reference;
  ASSERT_TRUE(MarginalizeDense(problem, all, eliminate, keep, &reference).ok());
  EXPECT_GT(reference.gradient.norm(), 1e-6);  // away from the optimum

  CondensedCore factorized, eliminated;
  ASSERT_TRUE(factorized.Build(problem, keys, edges, {&first, &second}).ok());
  ASSERT_TRUE(factorized.Factorize(keep).ok());
  ASSERT_TRUE(factorized.CondenseOnto(keep).ok());
  EXPECT_EQ(factorized.kept().keys, reference.keys);
  EXPECT_LT(RelativeDifference(factorized.kept().information, reference.information), 1e-9);
  EXPECT_LT(RelativeDifference(factorized.kept().gradient, reference.gradient), 1e-9);

  ASSERT_TRUE(eliminated.Build(copy, keys, copy_edges, {&first, &second}).ok());
  LinearizedMarginal marginal;
  ASSERT_TRUE(eliminated.Marginal(keep, &marginal).ok());
  Nudge(&problem, keep, 0.01);
  Nudge(&copy, keep, 0.01);
  ASSERT_TRUE(factorized.Relinearize(&problem).ok());
  ASSERT_TRUE(eliminated.Relinearize(&copy).ok());
  for (const Key key : keys) {
    EXPECT_LT((problem.Value(key) - copy.Value(key)).norm(), 1e-9) << "variable " << key;
  }
  ASSERT_TRUE(eliminated.Marginal(keep, &marginal).ok());
  EXPECT_LT(RelativeDifference(factorized.kept().information, marginal.information), 1e-9);
  EXPECT_LT(RelativeDifference(factorized.kept().gradient, marginal.gradient), 1e-8);
}

// Relinearizing a factorized core (conditional mean by one solve with the whole
// model's factor) moves the eliminated variables where the elimination's
// relinearization moves them, and leaves the same marginal on the same T.
TEST_P(CoreCondensationTest, FactorizedRelinearizationMatchesTheElimination) {
  const PoseGraph graph = TestGraph(GetParam(), 30, 0.5, 40, 0.5);
  GraphProblem a, b;
  std::vector<Key> keys;
  const std::vector<FactorId> edges_a = Load(graph, &a, &keys);
  const std::vector<FactorId> edges_b = Load(graph, &b, &keys);
  const std::vector<Key> keep = {keys[7], keys.back()};
  CondensedCore eliminated, factorized;
  ASSERT_TRUE(eliminated.Build(a, keys, edges_a, {}).ok());
  LinearizedMarginal marginal;
  ASSERT_TRUE(eliminated.Marginal(keep, &marginal).ok());
  ASSERT_TRUE(factorized.Build(b, keys, edges_b, {}).ok());
  ASSERT_TRUE(factorized.Factorize().ok());
  ASSERT_TRUE(factorized.CondenseOnto(keep).ok());
  // Move the kept variables a little, as a solve would.
  for (GraphProblem* problem : {&a, &b}) {
    Nudge(problem, keep, 0.01);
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

// A core whose prior is dense over every free variable (a summary's boundary prior) is
// stored and factored dense (Eigen's LLT, the kept variables ordered last): its
// marginal read off the factor (L_TT L_TTᵀ), grown by covariance columns, and after a
// relinearization, equals the dense reference and the (sparse, CHOLMOD) elimination.
TEST_P(CoreCondensationTest, DenseModelMatchesTheDenseReferenceAndTheElimination) {
  const PoseGraph graph = TestGraph(GetParam(), 30, 0.6, 50, 0.6);
  GraphProblem problem, other;
  std::vector<Key> keys;
  const std::vector<FactorId> edges = Load(graph, &problem, &keys);
  const std::vector<FactorId> other_edges = Load(graph, &other, &keys);
  // A dense positive-definite prior on every free variable.
  LinearizedMarginal prior =
      PriorAt(problem, std::vector<Key>(keys.begin() + 1, keys.end()));
  int n = 0;
  for (const VariableType type : prior.types) n += TangentSize(type);
  std::mt19937 random(11);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = 0.1 * normal(random);
  prior.information = a.transpose() * a + Eigen::MatrixXd::Identity(n, n);
  prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
  // The reference: the edges' dense Gauss-Newton model on every free variable (no
  // elimination), plus the prior, then the Schur complement by a dense LLT.
  LinearizedMarginal full;
  ASSERT_TRUE(MarginalizeDense(problem, edges, {}, prior.keys, &full).ok());
  ASSERT_EQ(full.keys, prior.keys);
  const Eigen::MatrixXd h = full.information + prior.information;
  const Eigen::VectorXd b = full.gradient + prior.gradient;
  const std::vector<Key> keep = {keys[4], keys[17], keys.back()};
  auto reference_on = [&](const std::vector<Key>& kept, LinearizedMarginal* reference) {
    std::vector<int> e, t;  // tangent indices in prior.keys order
    for (size_t i = 0, offset = 0; i < prior.keys.size(); ++i) {
      const int size = TangentSize(prior.types[i]);
      if (std::find(kept.begin(), kept.end(), prior.keys[i]) == kept.end()) {
        for (int j = 0; j < size; ++j) e.push_back(static_cast<int>(offset) + j);
      }
      offset += size;
    }
    for (const Key key : kept) {
      int offset = 0;
      size_t i = 0;
      for (; prior.keys[i] != key; ++i) offset += TangentSize(prior.types[i]);
      for (int j = 0; j < TangentSize(prior.types[i]); ++j) t.push_back(offset + j);
    }
    const int ne = static_cast<int>(e.size()), nt = static_cast<int>(t.size());
    Eigen::MatrixXd hee(ne, ne), het(ne, nt), htt(nt, nt);
    Eigen::VectorXd be(ne), bt(nt);
    for (int i = 0; i < ne; ++i) {
      be[i] = b[e[i]];
      for (int j = 0; j < ne; ++j) hee(i, j) = h(e[i], e[j]);
      for (int j = 0; j < nt; ++j) het(i, j) = h(e[i], t[j]);
    }
    for (int i = 0; i < nt; ++i) {
      bt[i] = b[t[i]];
      for (int j = 0; j < nt; ++j) htt(i, j) = h(t[i], t[j]);
    }
    const Eigen::LLT<Eigen::MatrixXd> llt(hee);
    if (llt.info() != Eigen::Success) return false;
    *reference = PriorAt(problem, kept);
    reference->information = htt - het.transpose() * llt.solve(het);
    reference->gradient = bt - het.transpose() * llt.solve(be);
    return true;
  };
  CondensedCore core;
  ASSERT_TRUE(core.Build(problem, keys, edges, {&prior}).ok());
  ASSERT_TRUE(core.Factorize(keep).ok());
  ASSERT_TRUE(core.CondenseOnto(keep).ok());  // the trailing block: read off the factor
  LinearizedMarginal reference;
  ASSERT_TRUE(reference_on(keep, &reference));
  EXPECT_EQ(core.kept().keys, reference.keys);
  EXPECT_LT(RelativeDifference(core.kept().information, reference.information), 1e-9);
  EXPECT_LT(RelativeDifference(core.kept().gradient, reference.gradient), 1e-9);
  EXPECT_LT(RelativeDifference(core.kept().linearization_point, reference.linearization_point),
            1e-15);
  EXPECT_GT(reference.gradient.norm(), 1e-6);
  // Grown by one more variable (covariance columns from the permuted dense factor).
  std::vector<Key> grown = keep;
  grown.push_back(keys[9]);
  ASSERT_TRUE(core.CondenseOnto({keys[9]}).ok());
  ASSERT_TRUE(reference_on(grown, &reference));
  EXPECT_EQ(core.kept().keys, reference.keys);
  EXPECT_LT(RelativeDifference(core.kept().information, reference.information), 1e-9);
  EXPECT_LT(RelativeDifference(core.kept().gradient, reference.gradient), 1e-9);

  // Relinearized after the kept variables moved: as the elimination's relinearization.
  CondensedCore eliminated;
  LinearizedMarginal marginal;
  ASSERT_TRUE(eliminated.Build(other, keys, other_edges, {&prior}).ok());
  ASSERT_TRUE(eliminated.Marginal(grown, &marginal).ok());
  EXPECT_LT(RelativeDifference(marginal.information, core.kept().information), 1e-9);
  for (GraphProblem* p : {&problem, &other}) {
    Nudge(p, grown, 0.02);
  }
  ASSERT_TRUE(eliminated.Relinearize(&other).ok());
  ASSERT_TRUE(core.Relinearize(&problem).ok());
  for (const Key key : keys) {
    EXPECT_LT((problem.Value(key) - other.Value(key)).norm(), 1e-9) << "variable " << key;
  }
  ASSERT_TRUE(eliminated.Marginal(grown, &marginal).ok());
  EXPECT_EQ(core.kept().keys, marginal.keys);
  EXPECT_LT(RelativeDifference(core.kept().information, marginal.information), 1e-9);
  EXPECT_LT(RelativeDifference(core.kept().gradient, marginal.gradient), 1e-8);
}

// `prior` (½δᵀΛδ + gᵀδ, δ = x ⊟ x̄) as its Gauss-Newton model in the tangent
// coordinates ε at the problem's current values y: J = ∂((y ⊞ ε) ⊟ x̄)/∂ε by central
// differences (independent of MinusWithTangentJacobian), Λ' = JᵀΛJ, g' = Jᵀ(g + Λδ_y),
// point y. For SE(2) J = I, so g' = g + Λ·(y ⊟ x̄) and Λ' = Λ.
LinearizedMarginal NumericReexpression(const GraphProblem& problem,
                                       const LinearizedMarginal& prior) {
  const int n = prior.TangentDimension();
  Eigen::VectorXd delta(n);
  Eigen::MatrixXd j = Eigen::MatrixXd::Zero(n, n);
  LinearizedMarginal out = prior;
  const double step = 1e-6;
  for (size_t k = 0, a = 0, t = 0; k < prior.keys.size(); ++k) {
    const VariableType type = prior.types[k];
    const Eigen::VectorXd& y = problem.Value(prior.keys[k]);
    const double* x_bar = prior.linearization_point.data() + a;
    MinusWithJacobian(type, y.data(), x_bar, delta.data() + t, nullptr);
    const int m = TangentSize(type);
    for (int i = 0; i < m; ++i) {
      Eigen::VectorXd e = Eigen::VectorXd::Zero(m), plus(y.size()), minus(y.size());
      Eigen::VectorXd d_plus(m), d_minus(m);
      e[i] = step;
      ManifoldPlus(type, y.data(), e.data(), plus.data());
      e[i] = -step;
      ManifoldPlus(type, y.data(), e.data(), minus.data());
      MinusWithJacobian(type, plus.data(), x_bar, d_plus.data(), nullptr);
      MinusWithJacobian(type, minus.data(), x_bar, d_minus.data(), nullptr);
      j.block(t, t + i, m, 1) = (d_plus - d_minus) / (2.0 * step);
    }
    out.linearization_point.segment(a, y.size()) = y;
    a += AmbientSize(type);
    t += m;
  }
  out.gradient = j.transpose() * (prior.gradient + prior.information * delta);
  out.information = j.transpose() * prior.information * j;
  return out;
}

// A sparse model's relinearization re-expresses the summary's priors at the new point
// (reusing the priors' part of H where their curvature is unchanged, SE(2)): its
// marginal equals that of a core built afresh at the new point with the priors
// re-expressed there by numeric differentiation (NumericReexpression), each round
// from the original priors.
// Two priors that share a variable (their curvature summed in one dense block), one
// of them split by the kept set (a kept variable inside the block).
TEST_P(CoreCondensationTest, RelinearizationWithPriorsMatchesAFreshBuild) {
  const PoseGraph graph = TestGraph(GetParam(), 30, 0.5, 40, 0.5);
  // Two overlapping priors, and one dense prior alone (a device's summary: the block of
  // the priors' variables is its Λ as it is).
  const std::vector<std::vector<int>> cases[] = {{{2, 3, 8}, {8, 20}}, {{9, 2, 14, 5}}};
  for (const std::vector<std::vector<int>>& on : cases) {
    GraphProblem problem;
    std::vector<Key> keys;
    const std::vector<FactorId> edges = Load(graph, &problem, &keys);
    std::mt19937 random(5);
    std::normal_distribution<double> normal;
    std::vector<LinearizedMarginal> priors;
    for (const std::vector<int>& indices : on) {
      std::vector<Key> prior_keys;
      for (const int i : indices) prior_keys.push_back(keys[i]);
      LinearizedMarginal prior = PriorAt(problem, prior_keys);
      int n = 0;
      for (const VariableType type : prior.types) n += TangentSize(type);
      Eigen::MatrixXd a(n, n);
      for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(random);
      prior.information = a.transpose() * a + Eigen::MatrixXd::Identity(n, n);
      prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
      priors.push_back(prior);
    }
    std::vector<const LinearizedMarginal*> pointers;
    for (const LinearizedMarginal& prior : priors) pointers.push_back(&prior);
    const std::vector<Key> keep = {keys[3], keys[12], keys.back()};
    CondensedCore core;
    ASSERT_TRUE(core.Build(problem, keys, edges, pointers).ok());
    ASSERT_TRUE(core.Factorize(keep).ok());
    ASSERT_TRUE(core.CondenseOnto(keep).ok());
    Nudge(&problem, keep, 0.03);
    std::vector<LinearizedMarginal> shifted = priors;
    for (int round = 0; round < 2; ++round) {  // the second reuses the reused part
      ASSERT_TRUE(core.Relinearize(&problem).ok());
      std::vector<const LinearizedMarginal*> shifted_pointers;
      for (size_t p = 0; p < priors.size(); ++p) {
        shifted[p] = NumericReexpression(problem, priors[p]);
        shifted_pointers.push_back(&shifted[p]);
      }
      CondensedCore fresh;
      ASSERT_TRUE(fresh.Build(problem, keys, edges, shifted_pointers).ok());
      LinearizedMarginal marginal;
      ASSERT_TRUE(fresh.Marginal(keep, &marginal).ok());
      EXPECT_EQ(core.kept().keys, marginal.keys);
      // Numeric differentiation of the chart limits SE(3) to about 1e-9.
      EXPECT_LT(RelativeDifference(core.kept().information, marginal.information), 1e-8)
          << priors.size() << " priors, round " << round;
      EXPECT_LT(RelativeDifference(core.kept().gradient, marginal.gradient), 1e-7)
          << priors.size() << " priors, round " << round;
      EXPECT_GT(marginal.gradient.norm(), 1e-6);
    }
  }
}

// The same with loop closures: the part the priors leave sparse is one component with
// cycles, which SE(3) factors in an AMD order of its block graph (BlockSparseCholesky),
// relinearized twice (the block analysis kept for the same pattern).
TEST_P(CoreCondensationTest, PriorsOnALoopyCoreMatchTheDenseReference) {
  const PoseGraph graph = TestGraph(GetParam(), 40, 0.5, 40, 0.5);
  GraphProblem problem;
  std::vector<Key> keys;
  const std::vector<FactorId> edges = Load(graph, &problem, &keys);
  const LinearizedMarginal prior = RandomPrior(problem, {keys[10], keys[30], keys[31]}, 6);
  const std::vector<Key> keep = {keys[5], keys[25], keys.back()};
  CondensedCore core;
  ASSERT_TRUE(core.Build(problem, keys, edges, {&prior}).ok());
  ASSERT_TRUE(core.Factorize(keep).ok());
  ASSERT_TRUE(core.CondenseOnto(keep).ok());
  for (int round = 0; round < 3; ++round) {
    if (round > 0) {
      Nudge(&problem, keep, 0.01);
      ASSERT_TRUE(core.Relinearize(&problem).ok());
    }
    // The reference at the core's point: its edges and the prior re-expressed there.
    const LinearizedMarginal shifted = NumericReexpression(problem, prior);
    GraphProblem copy;
    std::vector<Key> copy_keys;
    const std::vector<FactorId> copy_edges = Load(graph, &copy, &copy_keys);
    for (const Key key : keys) copy.SetValue(key, problem.Value(key));
    std::vector<FactorId> all = copy_edges;
    all.push_back(copy.AddFactor(MakeMarginalCost(shifted, 1e-14), shifted.keys));
    const std::vector<Key> eliminate = EliminatedKeys(keys, keep);
    LinearizedMarginal reference;
    ASSERT_TRUE(MarginalizeDense(copy, all, eliminate, keep, &reference).ok());
    EXPECT_GT(reference.gradient.norm(), 1e-6);
    EXPECT_EQ(core.kept().keys, reference.keys);
    EXPECT_LT(RelativeDifference(core.kept().information, reference.information), 1e-8)
        << round;
    EXPECT_LT(RelativeDifference(core.kept().gradient, reference.gradient), 1e-7) << round;
  }
}

// The Gauss-Newton model ½εᵀHε + bᵀε of `factors` plus `priors` over the free `keys`
// at the problem's values, by central differences of every residual (independent of
// FactorLinearizer): H = JᵀJ + ΣΛ', b = Jᵀr + Σg', the priors re-expressed at the
// problem's values (NumericReexpression).
struct NumericModel {
  Eigen::MatrixXd h;
  Eigen::VectorXd b;
  Eigen::MatrixXd j;        // the factors' stacked Jacobian
  Eigen::VectorXd r;        // and residual
  Eigen::VectorXd prior_b;  // the priors' part of b
};
NumericModel NumericGaussNewton(const GraphProblem& problem, const std::vector<FactorId>& factors,
                                const std::vector<LinearizedMarginal>& priors,
                                const std::vector<Key>& keys) {
  std::map<Key, int> offset;
  int n = 0;
  for (const Key key : keys) {
    if (problem.IsConstant(key)) continue;
    offset[key] = n;
    n += TangentSize(problem.Type(key));
  }
  NumericModel model{Eigen::MatrixXd::Zero(n, n), Eigen::VectorXd::Zero(n),
                     Eigen::MatrixXd::Zero(0, n), Eigen::VectorXd::Zero(0),
                     Eigen::VectorXd::Zero(n)};
  const double step = 1e-6;
  for (const FactorId id : factors) {
    const ceres::CostFunction& cost = *problem.CostFunction(id);
    const std::vector<Key>& on = problem.FactorKeys(id);
    std::vector<Eigen::VectorXd> values;
    for (const Key key : on) values.push_back(problem.Value(key));
    auto residual = [&](const std::vector<Eigen::VectorXd>& at) {
      std::vector<const double*> blocks;
      for (const Eigen::VectorXd& value : at) blocks.push_back(value.data());
      Eigen::VectorXd r(cost.num_residuals());
      EXPECT_TRUE(cost.Evaluate(blocks.data(), r.data(), nullptr));
      return r;
    };
    const Eigen::VectorXd r = residual(values);
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(r.size(), n);
    for (size_t k = 0; k < on.size(); ++k) {
      if (offset.count(on[k]) == 0) continue;
      const VariableType type = problem.Type(on[k]);
      for (int i = 0; i < TangentSize(type); ++i) {
        std::vector<Eigen::VectorXd> plus = values, minus = values;
        Eigen::VectorXd delta = Eigen::VectorXd::Zero(TangentSize(type));
        delta[i] = step;
        ManifoldPlus(type, values[k].data(), delta.data(), plus[k].data());
        delta[i] = -step;
        ManifoldPlus(type, values[k].data(), delta.data(), minus[k].data());
        j.col(offset.at(on[k]) + i) = (residual(plus) - residual(minus)) / (2.0 * step);
      }
    }
    model.h += j.transpose() * j;
    model.b += j.transpose() * r;
    model.j.conservativeResize(model.j.rows() + j.rows(), n);
    model.j.bottomRows(j.rows()) = j;
    model.r.conservativeResize(model.r.size() + r.size());
    model.r.tail(r.size()) = r;
  }
  for (const LinearizedMarginal& original : priors) {
    const LinearizedMarginal prior = NumericReexpression(problem, original);
    std::vector<int> rows;
    for (size_t k = 0; k < prior.keys.size(); ++k) {
      for (int i = 0; i < TangentSize(prior.types[k]); ++i) {
        rows.push_back(offset.at(prior.keys[k]) + i);
      }
    }
    for (size_t r = 0; r < rows.size(); ++r) {
      model.b[rows[r]] += prior.gradient[r];
      model.prior_b[rows[r]] += prior.gradient[r];
      for (size_t c = 0; c < rows.size(); ++c) model.h(rows[r], rows[c]) += prior.information(r, c);
    }
  }
  return model;
}

// Recentering a factorized core moves the eliminated variables where a relinearization
// moves them, keeps its curvature (Λ_T to the bit) and gives the linear term of the
// old H with b = J̄ᵀr + the priors' terms (residuals at the new point, Jacobians at
// the old): Schur complement by a dense numeric reference.
TEST_P(CoreCondensationTest, RecenteringKeepsTheCurvatureAndMovesTheGradient) {
  const PoseGraph graph = TestGraph(GetParam(), 30, 0.5, 40, 0.5);
  GraphProblem a, b;
  std::vector<Key> keys;
  const std::vector<FactorId> edges = Load(graph, &a, &keys);
  const std::vector<FactorId> edges_b = Load(graph, &b, &keys);
  const std::vector<LinearizedMarginal> priors = {RandomPrior(a, {keys[2], keys[3], keys[8]}, 3),
                                                  RandomPrior(a, {keys[8], keys[20]}, 4)};
  const std::vector<Key> keep = {keys[3], keys[12], keys.back()};
  CondensedCore recentered(CondensedCoreOptions{true}), relinearized;
  ASSERT_TRUE(recentered.Build(a, keys, edges, {&priors[0], &priors[1]}).ok());
  ASSERT_TRUE(relinearized.Build(b, keys, edges_b, {&priors[0], &priors[1]}).ok());
  for (CondensedCore* core : {&recentered, &relinearized}) {
    ASSERT_TRUE(core->Factorize(keep).ok());
    ASSERT_TRUE(core->CondenseOnto(keep).ok());
  }
  const NumericModel before = NumericGaussNewton(a, edges, priors, keys);
  const Eigen::MatrixXd information = recentered.kept().information;
  Nudge(&a, keep, 0.03);
  Nudge(&b, keep, 0.03);
  ASSERT_TRUE(recentered.Recenter(&a).ok());
  ASSERT_TRUE(relinearized.Relinearize(&b).ok());
  EXPECT_TRUE(recentered.recentered());
  EXPECT_FALSE(relinearized.recentered());
  for (const Key key : keys) {
    EXPECT_LT((a.Value(key) - b.Value(key)).norm(), 1e-12) << "variable " << key;
  }
  EXPECT_EQ(recentered.kept().information, information);
  const NumericModel after = NumericGaussNewton(a, edges, priors, keys);
  // T's tangent indices (keys[0] is constant: indices shift by one pose).
  std::vector<int> t_index, e_index;
  for (size_t k = 1, at = 0; k < keys.size(); ++k) {
    const int size = TangentSize(a.Type(keys[k]));
    const bool kept = std::find(keep.begin(), keep.end(), keys[k]) != keep.end();
    for (int i = 0; i < size; ++i) (kept ? t_index : e_index).push_back(static_cast<int>(at) + i);
    at += size;
  }
  // keep's order: keys[3], keys[12], keys.back() are increasing, as t_index is.
  auto part = [](const Eigen::MatrixXd& m, const std::vector<int>& rows, const std::vector<int>& cols) {
    Eigen::MatrixXd out(rows.size(), cols.size());
    for (size_t r = 0; r < rows.size(); ++r) {
      for (size_t c = 0; c < cols.size(); ++c) out(r, c) = m(rows[r], cols[c]);
    }
    return out;
  };
  const Eigen::MatrixXd h_ee = part(before.h, e_index, e_index);
  const Eigen::MatrixXd h_te = part(before.h, t_index, e_index);
  auto condensed_gradient = [&](const Eigen::VectorXd& b_all) -> Eigen::VectorXd {
    return part(b_all, t_index, {0}) - h_te * h_ee.llt().solve(part(b_all, e_index, {0}));
  };
  const Eigen::MatrixXd reference_information =
      part(before.h, t_index, t_index) - h_te * h_ee.llt().solve(h_te.transpose());
  const Eigen::VectorXd reference_gradient =
      condensed_gradient(before.j.transpose() * after.r + after.prior_b);
  EXPECT_LT(RelativeDifference(information, reference_information), 1e-6);
  EXPECT_LT(RelativeDifference(recentered.kept().gradient, reference_gradient), 1e-6);
  // Not the old point's gradient, nor the new point's exact one, nor the new point's
  // full relinearization.
  EXPECT_GT(RelativeDifference(condensed_gradient(before.b), reference_gradient), 1e-3);
  EXPECT_GT(RelativeDifference(condensed_gradient(after.b), reference_gradient), 1e-4);
  EXPECT_GT(RelativeDifference(relinearized.kept().gradient, reference_gradient), 1e-4);
  for (size_t i = 0, at = 0; i < keep.size(); ++i) {
    const Eigen::VectorXd& value = a.Value(keep[i]);
    EXPECT_EQ(recentered.kept().linearization_point.segment(at, value.size()), value);
    at += value.size();
  }
  // A relinearization then forms the curvature at the new point.
  ASSERT_TRUE(recentered.Relinearize(&a).ok());
  EXPECT_FALSE(recentered.recentered());
  EXPECT_GT(RelativeDifference(recentered.kept().information, information), 1e-4);
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, CoreCondensationTest, ::testing::Bool());

}  // namespace
}  // namespace csslam
