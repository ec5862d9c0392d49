// WindowSolver (the device's live solve) against an independent solver: Ceres on
// the same factors with the quadratic priors as their square-root residuals
// (MakeMarginalCost's factor as Ceres evaluates it; WindowSolver adds the same factor as
// its marginal, JᵀΛJ), both run to convergence from the same noisy start, in SE(2) and
// SE(3), with a constant variable inside the prior and a prior factor over twelve poses.

#include "estimator/window_solver.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <functional>
#include <random>
#include <set>
#include <tuple>
#include <vector>

#include <ceres/problem.h>
#include <Eigen/Cholesky>
#include <gtest/gtest.h>

#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "estimator/marginalization.h"
#include "factors/pose_manifolds.h"
#include "test/largest_difference.h"
#include "test/prior_at.h"

namespace csslam {
namespace {

PoseGraph MakeGraph(bool se3) {
  if (se3) {
    Grid3dOptions options;
    options.poses = 40;
    options.grid_size = 3;
    options.loop_closure_probability = 0.8;
    return GenerateGrid3d(options);
  }
  ManhattanOptions options;
  options.poses = 60;
  options.grid_size = 4;
  options.loop_closure_probability = 0.7;
  return GenerateManhattan(options);
}

// The graph's noisy guesses, the first pose constant; returns the edge factors.
std::vector<FactorId> Fill(const PoseGraph& graph, GraphProblem* problem) {
  for (const auto& [key, vertex] : graph.vertices) {
    problem->AddVariable(key, vertex.type, vertex.value);
  }
  problem->SetConstant(graph.vertices.begin()->first, true);
  std::vector<FactorId> edges;
  for (const Edge& edge : graph.edges) edges.push_back(problem->AddEdge(edge));
  return edges;
}

// The graph filled into a problem of its own, and a fresh solver's solve of it.
struct FilledProblem {
  explicit FilledProblem(const PoseGraph& graph) : factors(Fill(graph, &problem)) {}
  Status Solve(const std::vector<Key>& keys, const LinearizedMarginal* prior,
               const WindowSolverOptions& options, WindowSolverSummary* summary) {
    return WindowSolver().Solve(&problem, factors, keys, prior, options, summary);
  }
  GraphProblem problem;  // before `factors`, which Fill fills it for
  std::vector<FactorId> factors;
};

// Tolerances tight enough that a solve ends at Ceres' reference optimum, from the
// device's first radius.
WindowSolverOptions ToConvergence() {
  WindowSolverOptions options;
  options.max_iterations = 100;
  options.function_tolerance = 1e-15;
  options.parameter_tolerance = 1e-13;
  options.initial_trust_region_radius = 1e10;  // the device's setting
  return options;
}

// AᵀA for an n x n A of standard normal entries: a random positive semi-definite
// matrix (the tests' priors add a multiple of the identity).
Eigen::MatrixXd RandomGram(int n, std::mt19937* random) {
  std::normal_distribution<double> normal;
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(*random);
  return a.transpose() * a;
}

class WindowSolverTest : public ::testing::TestWithParam<bool> {};
// (SE(3), a prior wide enough that its block is factored dense apart from CHOLMOD's).
class WindowSolverPriorTest : public ::testing::TestWithParam<std::tuple<bool, bool>> {};

TEST_P(WindowSolverPriorTest, MatchesCeresWithTheSquareRootPrior) {
  const bool se3 = std::get<0>(GetParam());
  const bool dense_block = std::get<1>(GetParam());
  const PoseGraph graph = MakeGraph(se3);
  GraphProblem direct, reference;
  const std::vector<FactorId> edges = Fill(graph, &direct);
  Fill(graph, &reference);
  const std::vector<Key> keys = direct.Keys();

  // A positive-definite prior on the constant first pose and three others (or eleven
  // more: a dense block of 42 / 84 tangent dimensions), centred away from their current
  // values (a real pull: the optimum moves).
  LinearizedMarginal prior;
  std::vector<Key> prior_keys = {keys[0], keys[4], keys[9], keys[30]};
  if (dense_block) prior_keys.insert(prior_keys.end(), keys.begin() + 12, keys.begin() + 23);
  for (const Key key : prior_keys) {
    prior.keys.push_back(key);
    prior.types.push_back(direct.Type(key));
  }
  std::mt19937 random(3);
  std::normal_distribution<double> normal;
  int ambient = 0;
  for (const Key key : prior.keys) ambient += AmbientSize(direct.Type(key));
  prior.linearization_point.resize(ambient);
  ambient = 0;
  for (const Key key : prior.keys) {
    const VariableType type = direct.Type(key);
    Eigen::VectorXd nudge(TangentSize(type));
    for (int i = 0; i < nudge.size(); ++i) nudge[i] = 0.05 * normal(random);
    ManifoldPlus(type, direct.Value(key).data(), nudge.data(),
                 prior.linearization_point.data() + ambient);
    ambient += AmbientSize(type);
  }
  const int n = static_cast<int>(prior.keys.size()) * TangentSize(direct.Type(keys[4]));
  const int free_n = n - TangentSize(direct.Type(keys[0]));
  prior.information = 10.0 * (RandomGram(n, &random) + Eigen::MatrixXd::Identity(n, n));
  prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
  reference.AddFactor(MakeMarginalCost(prior, 1e-14), prior.keys);

  // A factor over more parameter blocks than any edge (an early loop-closure prior):
  // a weak quadratic pull of twelve poses towards their starting values.
  LinearizedMarginal wide =
      PriorAt(direct, std::vector<Key>(keys.begin() + 10, keys.begin() + 22));
  const int wn = 12 * TangentSize(direct.Type(keys[10]));
  wide.information = 0.5 * Eigen::MatrixXd::Identity(wn, wn);
  wide.information.diagonal(1).setConstant(0.1);
  wide.information.diagonal(-1).setConstant(0.1);
  wide.gradient = Eigen::VectorXd::Zero(wn);
  std::vector<FactorId> factors = edges;
  factors.push_back(direct.AddFactor(MakeMarginalCost(wide, 1e-14), wide.keys));
  reference.AddFactor(MakeMarginalCost(wide, 1e-14), wide.keys);

  ceres::Solver::Summary ceres_summary;
  reference.Solve(SparseSolverOptions(200, 1e-16, 1e-16, 1e-16), &ceres_summary);
  ASSERT_TRUE(ceres_summary.IsSolutionUsable());

  WindowSolver solver;
  const WindowSolverOptions options = ToConvergence();
  WindowSolverSummary summary;
  ASSERT_TRUE(solver.Solve(&direct, factors, keys, &prior, options, &summary).ok());
  EXPECT_TRUE(summary.converged);
  EXPECT_LT(summary.final_cost, summary.initial_cost);
  EXPECT_LT(LargestDifference(direct, reference), 1e-7);
  EXPECT_EQ(summary.dense_dimension, dense_block ? free_n : 0);
  if (dense_block) {
    // The first step, from the same start, with the dense block factored apart and
    // inside CHOLMOD's factorization: the same linear system, the same step.
    GraphProblem hybrid_step, whole_step;
    std::vector<FactorId> step_factors = Fill(graph, &hybrid_step);
    step_factors.push_back(hybrid_step.AddFactor(MakeMarginalCost(wide, 1e-14), wide.keys));
    Fill(graph, &whole_step);
    whole_step.AddFactor(MakeMarginalCost(wide, 1e-14), wide.keys);
    WindowSolverOptions one = options;
    one.max_iterations = 1;
    WindowSolverSummary hybrid_summary, whole_summary;
    ASSERT_TRUE(solver.Solve(&hybrid_step, step_factors, keys, &prior, one, &hybrid_summary)
                    .ok());
    one.min_dense_dimension = 0;
    WindowSolver whole_solver;
    ASSERT_TRUE(
        whole_solver.Solve(&whole_step, step_factors, keys, &prior, one, &whole_summary).ok());
    EXPECT_EQ(hybrid_summary.dense_dimension, free_n);
    EXPECT_EQ(whole_summary.dense_dimension, 0);
    EXPECT_EQ(hybrid_summary.successful_iterations, 1);
    GraphProblem start;
    Fill(graph, &start);
    EXPECT_GT(LargestDifference(hybrid_step, start), 1e-3);
    EXPECT_LT(LargestDifference(hybrid_step, whole_step), 1e-10);
  }
  // The same optimum, hence the same cost up to the square root's constant ½‖r₀‖².
  GraphProblem start;
  Fill(graph, &start);
  EXPECT_GT(LargestDifference(start, reference), 1e-3);  // the solve moved things
  // The time breakdown: every part ran, and the parts fit inside the whole.
  for (const double part : {summary.setup_time_s, summary.analysis_time_s,
                            summary.linearization_time_s, summary.evaluation_time_s,
                            summary.factorization_time_s, summary.linear_solve_time_s}) {
    EXPECT_GT(part, 0.0);
  }
  EXPECT_LE(summary.setup_time_s + summary.analysis_time_s + summary.linearization_time_s +
                summary.evaluation_time_s + summary.factorization_time_s +
                summary.linear_solve_time_s,
            summary.total_time_s);

  // Chord steps (one factorization reused while the steps are small) reach the same
  // optimum: the gradient is always the current point's.
  GraphProblem chord;
  std::vector<FactorId> chord_factors = Fill(graph, &chord);
  chord_factors.push_back(chord.AddFactor(MakeMarginalCost(wide, 1e-14), wide.keys));
  WindowSolverOptions chord_options = options;
  chord_options.reuse_factorization_below = 0.1;
  WindowSolverSummary chord_summary;
  ASSERT_TRUE(
      solver.Solve(&chord, chord_factors, keys, &prior, chord_options, &chord_summary).ok());
  EXPECT_LT(LargestDifference(chord, reference), 1e-7);
  EXPECT_LT(chord_summary.factorizations, chord_summary.iterations);

  // A second solve from the optimum with the default tolerances (the device's) ends at
  // once.
  WindowSolverOptions defaults;
  defaults.initial_trust_region_radius = 1e10;
  WindowSolverSummary again;
  ASSERT_TRUE(solver.Solve(&direct, factors, keys, &prior, defaults, &again).ok());
  EXPECT_TRUE(again.converged);
  EXPECT_LE(again.iterations, 2);
  EXPECT_LT(LargestDifference(direct, reference), 1e-7);
}

// A whole-window solve (no prior): the edges plus one dense prior factor over
// fifteen poses listed in reverse order (so its JᵀJ holds some pairs transposed), as
// the device's local prior is, and the constant first pose (a block held fixed inside
// the factor); the same optimum as Ceres.
TEST_P(WindowSolverTest, DenseFactorInAnyKeyOrderMatchesCeres) {
  const bool se3 = GetParam();
  const PoseGraph graph = MakeGraph(se3);
  GraphProblem direct, reference;
  std::vector<FactorId> factors = Fill(graph, &direct);
  Fill(graph, &reference);
  const std::vector<Key> keys = direct.Keys();
  std::vector<Key> reversed(keys.begin() + 5, keys.begin() + 20);
  std::reverse(reversed.begin(), reversed.end());
  reversed.push_back(keys[0]);  // constant (Fill)
  LinearizedMarginal dense = PriorAt(direct, reversed);
  const int n = static_cast<int>(reversed.size()) * TangentSize(direct.Type(keys[5]));
  std::mt19937 random(7);
  std::normal_distribution<double> normal;
  dense.information = RandomGram(n, &random) / n + Eigen::MatrixXd::Identity(n, n);
  dense.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return 0.1 * normal(random); });
  factors.push_back(direct.AddFactor(MakeMarginalCost(dense, 1e-14), dense.keys));
  reference.AddFactor(MakeMarginalCost(dense, 1e-14), dense.keys);

  ceres::Solver::Summary ceres_summary;
  reference.Solve(SparseSolverOptions(200, 1e-16, 1e-16, 1e-16), &ceres_summary);
  ASSERT_TRUE(ceres_summary.IsSolutionUsable());
  WindowSolver solver;
  const WindowSolverOptions options = ToConvergence();
  WindowSolverSummary summary;
  ASSERT_TRUE(solver.Solve(&direct, factors, keys, nullptr, options, &summary).ok());
  EXPECT_TRUE(summary.converged);
  EXPECT_LT(LargestDifference(direct, reference), 1e-7);
}

// The solver keeps its workspace across solves: a solve on the same window reuses the
// last symbolic analysis, and a changed window (a variable made constant, a factor
// dropped: another variable set and pattern) is analyzed again; the answers are those
// of a fresh solver either way.
TEST_P(WindowSolverTest, KeptWorkspaceGivesAFreshSolversAnswers) {
  const bool se3 = GetParam();
  const PoseGraph graph = MakeGraph(se3);
  GraphProblem kept_problem, fresh_problem;
  std::vector<FactorId> kept_factors = Fill(graph, &kept_problem);
  std::vector<FactorId> fresh_factors = Fill(graph, &fresh_problem);
  const std::vector<Key> keys = kept_problem.Keys();
  WindowSolverOptions options;
  options.max_iterations = 3;  // stop midway: any difference would show
  options.initial_trust_region_radius = 1e10;
  WindowSolver kept;
  auto solve_both = [&](int expected_analyses) {
    WindowSolverSummary kept_summary, fresh_summary;
    ASSERT_TRUE(
        kept.Solve(&kept_problem, kept_factors, keys, nullptr, options, &kept_summary).ok());
    WindowSolver fresh;
    ASSERT_TRUE(fresh.Solve(&fresh_problem, fresh_factors, keys, nullptr, options,
                            &fresh_summary)
                    .ok());
    EXPECT_EQ(kept.analyses(), expected_analyses);
    EXPECT_EQ(kept_summary.iterations, fresh_summary.iterations);
    // The same operations in the same order; only the rounding may differ, as Eigen's
    // vector loops (AVX with 16-byte aligned storage) split by the data's address.
    EXPECT_NEAR(kept_summary.final_cost, fresh_summary.final_cost,
                1e-12 * fresh_summary.final_cost);
    EXPECT_LT(LargestDifference(kept_problem, fresh_problem), 1e-12);
  };
  solve_both(1);
  solve_both(1);  // the same window: the analysis reused
  // Another variable set: a pose made constant.
  kept_problem.SetConstant(keys[7], true);
  fresh_problem.SetConstant(keys[7], true);
  solve_both(2);
  // Another factor set: the last edge (a loop closure or odometry) dropped.
  kept_problem.RemoveFactor(kept_factors.back());
  kept_factors.pop_back();
  fresh_problem.RemoveFactor(fresh_factors.back());
  fresh_factors.pop_back();
  solve_both(3);
  solve_both(3);
}

// The kept layout (variables met before, factors read before: WindowSolver keeps them
// while the problem only grows) follows a window as the device's does between solves:
// it grows by new poses and their factors, gains a prior factor and a dense prior,
// loses a pose with its factors and a prior factor (the problem reshaped), and grows
// again. Every solve gives a fresh solver's answers on the same problem.
TEST_P(WindowSolverTest, KeptLayoutFollowsAGrowingAndShrinkingWindow) {
  const bool se3 = GetParam();
  const PoseGraph graph = MakeGraph(se3);
  const std::vector<Key> all = [&] {
    std::vector<Key> keys;
    for (const auto& [key, vertex] : graph.vertices) keys.push_back(key);
    return keys;
  }();
  GraphProblem kept_problem, fresh_problem;
  // Both problems get the same calls, so the same keys and factor ids.
  auto both = [&](const std::function<void(GraphProblem*)>& change) {
    change(&kept_problem);
    change(&fresh_problem);
  };
  // Poses [0, count) and the edges among them not added yet.
  size_t added_edges = 0;
  std::vector<bool> edge_added(graph.edges.size(), false);
  std::mt19937 random(13);
  std::normal_distribution<double> normal;
  std::set<Key> dropped;
  auto grow_to = [&](size_t count) {
    const std::set<Key> window(all.begin(), all.begin() + std::min(count, all.size()));
    for (const Key key : window) {
      if (kept_problem.HasVariable(key) || dropped.count(key) > 0) continue;
      // Away from the optimum, as a step's new poses are.
      const VariableType type = graph.vertices.at(key).type;
      Eigen::VectorXd nudge(TangentSize(type)), value(AmbientSize(type));
      for (int i = 0; i < nudge.size(); ++i) nudge[i] = 0.05 * normal(random);
      ManifoldPlus(type, graph.vertices.at(key).value.data(), nudge.data(), value.data());
      both([&](GraphProblem* problem) { problem->AddVariable(key, type, value); });
    }
    for (size_t e = 0; e < graph.edges.size(); ++e) {
      const Edge& edge = graph.edges[e];
      if (edge_added[e] || window.count(edge.from) == 0 || window.count(edge.to) == 0) continue;
      if (!kept_problem.HasVariable(edge.from) || !kept_problem.HasVariable(edge.to)) continue;
      both([&](GraphProblem* problem) { problem->AddEdge(edge); });
      edge_added[e] = true;
      ++added_edges;
    }
  };
  WindowSolverOptions options;
  options.max_iterations = 3;  // stop midway: any difference would show
  options.initial_trust_region_radius = 1e10;
  WindowSolver kept;
  auto solve_both = [&](const LinearizedMarginal* prior) {
    WindowSolverSummary kept_summary, fresh_summary;
    ASSERT_TRUE(kept.Solve(&kept_problem, kept_problem.FactorIds(), kept_problem.Keys(), prior,
                           options, &kept_summary)
                    .ok());
    WindowSolver fresh;
    ASSERT_TRUE(fresh.Solve(&fresh_problem, fresh_problem.FactorIds(), fresh_problem.Keys(),
                            prior, options, &fresh_summary)
                    .ok());
    EXPECT_EQ(kept_summary.iterations, fresh_summary.iterations);
    EXPECT_GE(kept_summary.successful_iterations, 1);
    // The same operations in the same order (see KeptWorkspaceGivesAFreshSolversAnswers).
    EXPECT_NEAR(kept_summary.initial_cost, fresh_summary.initial_cost,
                1e-12 * fresh_summary.initial_cost);
    EXPECT_NEAR(kept_summary.final_cost, fresh_summary.final_cost,
                1e-12 * fresh_summary.final_cost);
    EXPECT_LT(LargestDifference(kept_problem, fresh_problem), 1e-12);
  };
  grow_to(25);
  both([&](GraphProblem* problem) { problem->SetConstant(all[0], true); });
  solve_both(nullptr);
  grow_to(32);  // new poses and factors only: the kept layout read on
  solve_both(nullptr);
  // A prior factor over five poses (an addition) and then a dense prior as well.
  LinearizedMarginal piece = PriorAt(kept_problem, {all[12], all[14], all[16], all[18], all[20]});
  const int n = 5 * TangentSize(kept_problem.Type(all[12]));
  piece.information = RandomGram(n, &random) / n + Eigen::MatrixXd::Identity(n, n);
  piece.gradient = Eigen::VectorXd::Zero(n);
  FactorId piece_id = -1;
  both([&](GraphProblem* problem) {
    piece_id = problem->AddFactor(MakeMarginalCost(piece, 1e-14), piece.keys);
  });
  grow_to(36);
  solve_both(nullptr);
  LinearizedMarginal dense = PriorAt(kept_problem, {all[30], all[31], all[33]});
  const int dn = 3 * TangentSize(kept_problem.Type(all[30]));
  dense.information = 5.0 * (RandomGram(dn, &random) + Eigen::MatrixXd::Identity(dn, dn));
  dense.gradient = Eigen::VectorXd::Zero(dn);
  solve_both(&dense);
  // A pose dropped with its factors, the prior factor dropped: the problem reshaped.
  both([&](GraphProblem* problem) {
    problem->RemoveVariable(all[5]);
    problem->RemoveFactor(piece_id);
  });
  dropped.insert(all[5]);
  solve_both(&dense);
  grow_to(44);
  solve_both(nullptr);
  EXPECT_GT(added_edges, 40u);
}

// The first step against an independent dense Gauss-Newton step: Ceres' Jacobian of
// the same factors and the prior as its square-root residual at the start, H = JᵀJ and
// g = Jᵀr, δ = −H⁻¹g (the device's radius makes the damping negligible). The prior has
// no constant variable and 45 / 90 dimensions: in SE(2) Λ is added as it is (identity
// Jacobians), and its block is factored dense apart from CHOLMOD's.
// stop_after_step ends the solve at the first accepted step it returns true for: the
// variables are where a solve of that many iterations leaves them, and without it the
// same solve goes on.
TEST_P(WindowSolverTest, StopAfterStepEndsTheSolveThere) {
  const PoseGraph graph = MakeGraph(GetParam());
  FilledProblem stopped_problem(graph), short_problem(graph), full_problem(graph);
  const std::vector<Key> keys = stopped_problem.problem.Keys();
  WindowSolverOptions options;
  options.max_iterations = 10;
  options.initial_trust_region_radius = 1e10;
  WindowSolverSummary full;
  ASSERT_TRUE(full_problem.Solve(keys, nullptr, options, &full).ok());
  ASSERT_GE(full.successful_iterations, 2);  // the control: the solve goes on
  EXPECT_FALSE(full.stopped);

  int calls = 0;
  WindowSolverOptions stopping = options;
  stopping.stop_after_step = [&calls] { return ++calls == 1; };
  WindowSolverSummary stopped;
  ASSERT_TRUE(stopped_problem.Solve(keys, nullptr, stopping, &stopped).ok());
  EXPECT_TRUE(stopped.stopped);
  EXPECT_EQ(calls, 1);
  EXPECT_EQ(stopped.successful_iterations, 1);

  WindowSolverOptions one = options;
  one.max_iterations = stopped.iterations;
  WindowSolverSummary short_summary;
  ASSERT_TRUE(short_problem.Solve(keys, nullptr, one, &short_summary).ok());
  EXPECT_EQ(short_summary.successful_iterations, 1);
  EXPECT_LT(LargestDifference(stopped_problem.problem, short_problem.problem), 1e-12);
  EXPECT_GT(LargestDifference(stopped_problem.problem, full_problem.problem), 1e-9);
}

// Options out of range are named; the defaults are valid.
TEST(WindowSolverOptionsTest, IsValidNamesTheFieldOutOfRange) {
  std::string error;
  EXPECT_TRUE(WindowSolverOptions().IsValid(&error)) << error;
  const auto invalid = [](void (*set)(WindowSolverOptions*)) {
    WindowSolverOptions options;
    set(&options);
    std::string error;
    EXPECT_FALSE(options.IsValid(&error));
    return error;
  };
  EXPECT_NE(invalid([](WindowSolverOptions* o) { o->max_iterations = 0; }).find("max_iterations"),
            std::string::npos);
  EXPECT_NE(invalid([](WindowSolverOptions* o) { o->function_tolerance = -1.0; })
                .find("function_tolerance"),
            std::string::npos);
  EXPECT_NE(invalid([](WindowSolverOptions* o) { o->parameter_tolerance = NAN; })
                .find("parameter_tolerance"),
            std::string::npos);
  EXPECT_NE(invalid([](WindowSolverOptions* o) { o->initial_trust_region_radius = 0.0; })
                .find("initial_trust_region_radius"),
            std::string::npos);
  EXPECT_NE(invalid([](WindowSolverOptions* o) { o->reuse_factorization_below = INFINITY; })
                .find("reuse_factorization_below"),
            std::string::npos);
}

// BriefReport states the counts and the ending the summary holds.
TEST_P(WindowSolverTest, BriefReportStatesTheSolve) {
  const PoseGraph graph = MakeGraph(GetParam());
  FilledProblem problem(graph);
  WindowSolverSummary summary;
  ASSERT_TRUE(problem.Solve(problem.problem.Keys(), nullptr, ToConvergence(), &summary).ok());
  ASSERT_TRUE(summary.converged);
  const std::string report = summary.BriefReport();
  EXPECT_NE(report.find(std::to_string(summary.iterations) + " iterations"), std::string::npos)
      << report;
  EXPECT_NE(report.find(std::to_string(summary.factorizations) + " factorizations"),
            std::string::npos)
      << report;
  EXPECT_NE(report.find("converged"), std::string::npos) << report;
  summary.converged = false;
  summary.stopped = true;
  EXPECT_NE(summary.BriefReport().find("stopped by the caller"), std::string::npos);
}

// stop_after_step may move the prior's linear term and point in place and let the solve
// go on (the device recentering its core): the solve then ends at the optimum of the
// new model, where a solve given that model from the start ends, not at the old one's.
TEST_P(WindowSolverTest, APriorRecenteredAfterAStepIsTheOneSolved) {
  const PoseGraph graph = MakeGraph(GetParam());
  FilledProblem changed_problem(graph), fresh_problem(graph), old_problem(graph);
  const std::vector<Key> keys = changed_problem.problem.Keys();
  std::mt19937 random(11);
  std::normal_distribution<double> normal;
  LinearizedMarginal prior = PriorAt(changed_problem.problem, {keys[3], keys[8], keys[21]});
  int n = 0;
  for (const VariableType type : prior.types) n += TangentSize(type);
  prior.information = 10.0 * (RandomGram(n, &random) + Eigen::MatrixXd::Identity(n, n));
  prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
  // The new model: the same curvature, another point (nudged) and linear term.
  LinearizedMarginal moved = prior;
  for (size_t i = 0, a = 0; i < moved.keys.size(); ++i) {
    const VariableType type = moved.types[i];
    const Eigen::VectorXd nudge = Eigen::VectorXd::Constant(TangentSize(type), 0.02);
    Eigen::VectorXd value(AmbientSize(type));
    ManifoldPlus(type, prior.linearization_point.data() + a, nudge.data(), value.data());
    moved.linearization_point.segment(a, value.size()) = value;
    a += AmbientSize(type);
  }
  moved.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });

  LinearizedMarginal live = prior;  // changed in place after the first accepted step
  int calls = 0;
  WindowSolverOptions options = ToConvergence();
  options.stop_after_step = [&] {
    if (++calls == 1) {
      live.gradient = moved.gradient;
      live.linearization_point = moved.linearization_point;
    }
    return false;
  };
  WindowSolverSummary changed, fresh, old;
  ASSERT_TRUE(changed_problem.Solve(keys, &live, options, &changed).ok());
  EXPECT_GE(calls, 2);  // it went on after the change
  EXPECT_FALSE(changed.stopped);
  ASSERT_TRUE(fresh_problem.Solve(keys, &moved, ToConvergence(), &fresh).ok());
  ASSERT_TRUE(old_problem.Solve(keys, &prior, ToConvergence(), &old).ok());
  EXPECT_LT(LargestDifference(changed_problem.problem, fresh_problem.problem), 1e-7);
  EXPECT_GT(LargestDifference(changed_problem.problem, old_problem.problem), 1e-4);
}

TEST_P(WindowSolverTest, FirstStepIsTheDenseGaussNewtonStep) {
  const bool se3 = GetParam();
  const PoseGraph graph = MakeGraph(se3);
  GraphProblem direct, reference;
  const std::vector<FactorId> edges = Fill(graph, &direct);
  Fill(graph, &reference);
  const std::vector<Key> keys = direct.Keys();
  std::vector<Key> prior_keys(keys.begin() + 20, keys.begin() + 35);
  LinearizedMarginal prior = PriorAt(direct, prior_keys);
  const int n = static_cast<int>(prior_keys.size()) * TangentSize(direct.Type(keys[1]));
  std::mt19937 random(7);
  std::normal_distribution<double> normal;
  prior.information = RandomGram(n, &random) + Eigen::MatrixXd::Identity(n, n);
  prior.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return 10.0 * normal(random); });
  reference.AddFactor(MakeMarginalCost(prior, 1e-14), prior.keys);

  // The dense reference step over the free variables, in `keys` order.
  std::vector<Key> free_keys;
  ceres::Problem::EvaluateOptions evaluate;
  for (const Key key : keys) {
    if (reference.IsConstant(key)) continue;
    free_keys.push_back(key);
    evaluate.parameter_blocks.push_back(reference.MutableData(key));
  }
  double cost = 0.0;
  std::vector<double> residuals;
  ceres::CRSMatrix crs;
  ASSERT_TRUE(reference.problem().Evaluate(evaluate, &cost, &residuals, nullptr, &crs));
  Eigen::MatrixXd jacobian = Eigen::MatrixXd::Zero(crs.num_rows, crs.num_cols);
  for (int r = 0; r < crs.num_rows; ++r) {
    for (int k = crs.rows[r]; k < crs.rows[r + 1]; ++k) jacobian(r, crs.cols[k]) = crs.values[k];
  }
  const Eigen::VectorXd r = Eigen::Map<const Eigen::VectorXd>(residuals.data(), residuals.size());
  const Eigen::VectorXd step =
      -(jacobian.transpose() * jacobian).ldlt().solve(jacobian.transpose() * r);
  for (size_t i = 0, t = 0; i < free_keys.size(); ++i) {
    const VariableType type = reference.Type(free_keys[i]);
    Eigen::VectorXd value(AmbientSize(type));
    ManifoldPlus(type, reference.Value(free_keys[i]).data(), step.data() + t, value.data());
    reference.SetValue(free_keys[i], value);
    t += TangentSize(type);
  }

  WindowSolver solver;
  WindowSolverOptions one = ToConvergence();
  one.max_iterations = 1;
  WindowSolverSummary summary;
  ASSERT_TRUE(solver.Solve(&direct, edges, keys, &prior, one, &summary).ok());
  EXPECT_EQ(summary.successful_iterations, 1);
  EXPECT_EQ(summary.dense_dimension, n);
  EXPECT_GT(step.lpNorm<Eigen::Infinity>(), 1e-2);
  EXPECT_LT(LargestDifference(direct, reference), 1e-7);
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, WindowSolverTest, ::testing::Bool());
INSTANTIATE_TEST_SUITE_P(BothManifoldsBothFactorizations, WindowSolverPriorTest,
                         ::testing::Combine(::testing::Bool(), ::testing::Bool()));

}  // namespace
}  // namespace csslam
