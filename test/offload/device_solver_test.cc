// DeviceSolver's settling of a new core (DeviceSolverOptions::relinearize_core_after_summary): right after
// SetCore, one live solve and the core relinearized where it puts the kept variables,
// so that the next step's solve needs no relinearization inside it; the answer is the
// one an unsettled solver reaches after its own relinearizations. And its first solve
// ended at the inline relinearization (InlineRelinearization::kStopAndResolve), the same
// answer; and an inline recentering (kRecenter) caught up after the answer; and the
// relinearizations' timings. And the floored condensed prior after a recentering.

#include "offload/device_solver.h"

#include <algorithm>
#include <set>
#include <vector>

#include <Eigen/Eigenvalues>
#include <ceres/solver.h>
#include <gtest/gtest.h>

#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "estimator/core_condensation.h"
#include "estimator/eigenvalue_floor.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "estimator/marginalization.h"
#include "estimator/scoped_timer.h"
#include "estimator/window_solver.h"
#include "test/largest_difference.h"
#include "test/prior_at.h"

namespace csslam {
namespace {

constexpr int kPoses = 60;
constexpr int kCorePoses = 40;

// A Manhattan world at its noisy guesses, split as after a summary: the first
// kCorePoses poses are the separators (the edges among them and a dense prior on the
// first three, its factor in the problem as the device holds it), the rest are newer
// and their factors live. The live factors pull the core's newest poses well away from
// the guesses, as the device's newer steps pull the separators off the server's values.
struct Scenario {
  GraphProblem problem;
  std::vector<Key> core;
  std::vector<FactorId> core_edges;
  std::vector<FactorId> prior_factors;
  LinearizedMarginal projected;

  Scenario() {
    ManhattanOptions options;
    options.poses = kPoses;
    options.grid_size = 4;
    options.loop_closure_probability = 0.7;
    options.sigma_rotation = 0.03;
    const PoseGraph graph = GenerateManhattan(options);
    for (const auto& [key, vertex] : graph.vertices) {
      problem.AddVariable(key, vertex.type, vertex.value);
      if (static_cast<int>(core.size()) < kCorePoses) core.push_back(key);
    }
    const Key last_core = core.back();
    for (const Edge& edge : graph.edges) {
      const FactorId id = problem.AddEdge(edge);
      if (edge.from <= last_core && edge.to <= last_core) core_edges.push_back(id);
    }
    LinearizedMarginal prior = PriorAt(problem, {core[0], core[1], core[2]});
    prior.information = 1e4 * Eigen::MatrixXd::Identity(9, 9);
    prior.information.topRightCorner(3, 3) = -5e3 * Eigen::MatrixXd::Identity(3, 3);
    prior.information.bottomLeftCorner(3, 3) = -5e3 * Eigen::MatrixXd::Identity(3, 3);
    prior.gradient = Eigen::VectorXd::Zero(9);
    ceres::CostFunction* cost = MakeMarginalCost(prior, 1e-10, &projected);
    EXPECT_NE(cost, nullptr);
    prior_factors.push_back(problem.AddFactor(cost, prior.keys));
  }

  void SetCore(DeviceSolver* solver) const {
    solver->SetCore(problem, core, core_edges, prior_factors, {&projected});
  }
};

ceres::Solver::Options StepOptions() {
  ceres::Solver::Options options;
  options.max_num_iterations = 10;
  return options;
}

// A solver on its own copy of the scenario, its core set, as the tests compare two
// solvers' options side by side.
struct SolverOnScenario {
  explicit SolverOnScenario(const DeviceSolverOptions& options) : solver(options) {
    scenario.SetCore(&solver);
  }
  // One step's solve.
  void Solve() {
    WindowSolverSummary summary;
    solver.Solve(&scenario.problem, StepOptions(), &summary);
  }
  // `steps` more steps on the same factors, as the device runs them: RelinearizeAfterAnswer
  // (relinearizing where the last solve ended, past its threshold), then Solve.
  void RunSteps(int steps) {
    for (int step = 0; step < steps; ++step) {
      solver.RelinearizeAfterAnswer(&scenario.problem);
      Solve();
    }
  }
  Scenario scenario;
  DeviceSolver solver;
};

// No settling, and RelinearizeAfterAnswer relinearizing at every point: two solvers side by side
// both run to the whole problem's optimum.
DeviceSolverOptions RelinearizingEverywhere() {
  DeviceSolverOptions options;
  options.relinearize_core_after_summary = false;
  options.relinearize_rotation_rad = 1e-12;
  return options;
}

double LargestDifference(const SolverOnScenario& a, const SolverOnScenario& b) {
  return LargestDifference(a.scenario.problem, b.scenario.problem);
}

TEST(DeviceSolverTest, SettlingMovesTheCoreRelinearizationOutOfTheNextStep) {
  DeviceSolverOptions unsettled_options;
  unsettled_options.relinearize_core_after_summary = false;
  SolverOnScenario unsettled(unsettled_options);
  ASSERT_TRUE(unsettled.solver.has_core());
  unsettled.Solve();
  // The control: without settling, the step's own solve moves the core far enough to
  // relinearize inside it.
  EXPECT_GE(unsettled.solver.relinearizations(), 1);

  SolverOnScenario settled{DeviceSolverOptions()};
  ASSERT_TRUE(settled.solver.has_core());
  settled.solver.RelinearizeCoreAtLiveEstimate(&settled.scenario.problem, StepOptions());
  const int after_settling = settled.solver.relinearizations();
  EXPECT_GE(after_settling, 1);
  settled.Solve();
  EXPECT_EQ(settled.solver.relinearizations(), after_settling)
      << "the step after settling relinearized inside its solve";
  EXPECT_TRUE(settled.solver.has_core());

  // Both end at the same estimate once each has relinearized where it converged: the
  // settling changes when the work is done, not the answer.
  unsettled.RunSteps(3);
  settled.RunSteps(3);
  EXPECT_LT(LargestDifference(settled, unsettled), 1e-6);
}

// Ending the step's first solve once a kept variable has rotated past the inline
// threshold (kStopAndResolve against kResolve) changes where the core is relinearized, not
// where the estimate ends.
TEST(DeviceSolverTest, StoppingAtTheRelinearizationReachesTheSameEstimate) {
  DeviceSolverOptions converging_options = RelinearizingEverywhere();
  converging_options.inline_relinearization = InlineRelinearization::kResolve;
  DeviceSolverOptions stopping_options = converging_options;
  stopping_options.inline_relinearization = InlineRelinearization::kStopAndResolve;
  SolverOnScenario converging(converging_options), stopping(stopping_options);
  ASSERT_TRUE(converging.solver.has_core());
  ASSERT_TRUE(stopping.solver.has_core());
  converging.Solve();
  stopping.Solve();
  // The step relinearizes inside its solve.
  EXPECT_GE(converging.solver.relinearizations(), 1);
  EXPECT_GE(stopping.solver.relinearizations(), 1);
  EXPECT_TRUE(stopping.solver.has_core());
  // The first solves stopped at different points, so the cores were relinearized at
  // different points.
  EXPECT_GT(LargestDifference(stopping, converging), 1e-9);
  converging.RunSteps(5);
  stopping.RunSteps(5);
  EXPECT_LT(LargestDifference(stopping, converging), 1e-6);
}

// Recentering the core inside the step's solve (kRecenter) answers from a model
// with the old curvature, so the step's answer differs from a full relinearization's;
// RelinearizeAfterAnswer then relinearizes in full however little the variables moved since, and
// the estimate ends where the full relinearizations take it.
TEST(DeviceSolverTest, RecenteringInsideTheStepIsCompletedAfterTheAnswer) {
  const DeviceSolverOptions full_options = RelinearizingEverywhere();
  DeviceSolverOptions recentering_options = full_options;
  recentering_options.inline_relinearization = InlineRelinearization::kRecenter;
  SolverOnScenario full(full_options), recentering(recentering_options);
  full.Solve();
  recentering.Solve();
  EXPECT_EQ(recentering.solver.relinearizations(), full.solver.relinearizations());
  EXPECT_GE(recentering.solver.relinearizations(), 1);  // inside the step's solve
  ASSERT_TRUE(recentering.solver.has_core());
  const double answers_apart = LargestDifference(recentering, full);
  EXPECT_GT(answers_apart, 1e-6);
  EXPECT_LT(answers_apart, 0.05);
  // Caught up after the answer, with the relinearization threshold out of reach.
  DeviceSolverOptions lazy_options = recentering_options;
  lazy_options.relinearize_rotation_rad = 10.0;
  SolverOnScenario lazy(lazy_options);
  lazy.Solve();
  const int inside = lazy.solver.relinearizations();
  EXPECT_TRUE(lazy.solver.RelinearizeAfterAnswer(&lazy.scenario.problem));
  EXPECT_EQ(lazy.solver.relinearizations(), inside + 1);
  EXPECT_FALSE(lazy.solver.RelinearizeAfterAnswer(&lazy.scenario.problem));  // caught up: nothing left
  full.RunSteps(5);
  recentering.RunSteps(5);
  EXPECT_LT(LargestDifference(recentering, full), 1e-6);
}

// The step's relinearization time (what Device reports per step) is part of the step's
// solve, and the dense factorization's is part of it; without a relinearization
// neither grows.
TEST(DeviceSolverTest, RelinearizationTimesArePartsOfTheSolve) {
  DeviceSolverOptions options;
  options.relinearize_core_after_summary = false;
  SolverOnScenario timed(options);
  ASSERT_TRUE(timed.solver.has_core());
  EXPECT_EQ(timed.solver.relinearization_time_s(), 0.0);
  const double dense_at_set_core = timed.solver.dense_factorization_time_s();
  EXPECT_GT(dense_at_set_core, 0.0);  // SetCore factorized the prior's block
  double solve_s = 0.0;
  {
    const ScopedTimer timer(&solve_s);
    timed.Solve();
  }
  ASSERT_GE(timed.solver.relinearizations(), 1);  // inside the step's solve
  const double relinearization_s = timed.solver.relinearization_time_s();
  const double dense_s = timed.solver.dense_factorization_time_s() - dense_at_set_core;
  EXPECT_GT(dense_s, 0.0);
  EXPECT_LT(dense_s, relinearization_s);
  EXPECT_LT(relinearization_s, solve_s);
  // Far below the threshold: a step without relinearization adds to neither.
  DeviceSolverOptions lazy_options = options;
  lazy_options.inline_relinearize_rotation_rad = 10.0;
  lazy_options.relinearize_rotation_rad = 10.0;
  SolverOnScenario lazy(lazy_options);
  const double dense_before = lazy.solver.dense_factorization_time_s();
  lazy.RunSteps(2);
  EXPECT_EQ(lazy.solver.relinearizations(), 0);
  EXPECT_EQ(lazy.solver.relinearization_time_s(), 0.0);
  EXPECT_EQ(lazy.solver.dense_factorization_time_s(), dense_before);
}

TEST(DeviceSolverTest, SettlingWithoutACoreChangesNothing) {
  Scenario scenario;
  const std::vector<Key> keys = scenario.problem.Keys();
  std::vector<Eigen::VectorXd> before;
  for (const Key key : keys) before.push_back(scenario.problem.Value(key));
  DeviceSolver solver{DeviceSolverOptions()};
  solver.RelinearizeCoreAtLiveEstimate(&scenario.problem, StepOptions());
  EXPECT_EQ(solver.relinearizations(), 0);
  for (size_t i = 0; i < keys.size(); ++i) {
    EXPECT_EQ(scenario.problem.Value(keys[i]), before[i]) << "variable " << keys[i];
  }
}

// condensed_prior_floor: the live solve minimizes the live factors plus the core's
// marginal onto T floored on every direction of its unit-diagonal form. The reference
// condenses the same core itself (CondensedCore::Marginal), floors it with Eigen's own
// eigen-decomposition and solves the live factors with it; both run to convergence
// without relinearizing, so they minimize the same function.
TEST(DeviceSolverTest, TheCondensedPriorFloorIsTheFlooredMarginalOntoT) {
  constexpr double kFloor = 0.3;  // high enough to raise some of Λ_T's directions
  DeviceSolverOptions options;
  options.relinearize_core_after_summary = false;
  options.relinearize_rotation_rad = 0.0;
  options.inline_relinearize_rotation_rad = 0.0;
  options.condensed_prior_floor = kFloor;
  ceres::Solver::Options converge = StepOptions();
  converge.max_num_iterations = 200;
  SolverOnScenario floored(options);
  WindowSolverSummary summary;
  floored.solver.Solve(&floored.scenario.problem, converge, &summary);
  options.condensed_prior_floor = 0.0;
  SolverOnScenario plain(options);
  plain.solver.Solve(&plain.scenario.problem, converge, &summary);

  Scenario reference;
  CondensedCore core;
  ASSERT_TRUE(core.Build(reference.problem, reference.core, reference.core_edges,
                         {&reference.projected})
                  .ok());
  std::set<FactorId> in_core(reference.core_edges.begin(), reference.core_edges.end());
  in_core.insert(reference.prior_factors.begin(), reference.prior_factors.end());
  std::vector<FactorId> live;
  std::set<Key> variables, kept;
  for (const FactorId id : reference.problem.FactorIds()) {
    if (in_core.count(id) > 0) continue;
    live.push_back(id);
    for (const Key key : reference.problem.FactorKeys(id)) {
      variables.insert(key);
      if (core.Contains(key)) kept.insert(key);
    }
  }
  ASSERT_FALSE(kept.empty());
  LinearizedMarginal marginal;
  ASSERT_TRUE(core.Marginal(std::vector<Key>(kept.begin(), kept.end()), &marginal).ok());
  const Eigen::VectorXd scale = marginal.information.diagonal().cwiseSqrt().cwiseInverse();
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(
      scale.asDiagonal() * marginal.information * scale.asDiagonal());
  ASSERT_LT(eigen.eigenvalues().minCoeff(), kFloor);  // the floor changes Λ_T
  LinearizedMarginal expected = marginal;
  expected.information = scale.cwiseInverse().asDiagonal() * eigen.eigenvectors() *
                         eigen.eigenvalues().cwiseMax(kFloor).asDiagonal() *
                         eigen.eigenvectors().transpose() * scale.cwiseInverse().asDiagonal();
  WindowSolverOptions window_options;
  window_options.max_iterations = 200;
  window_options.function_tolerance = 1e-14;
  window_options.parameter_tolerance = 1e-14;
  WindowSolver window;
  ASSERT_TRUE(window.Solve(&reference.problem, live,
                           std::vector<Key>(variables.begin(), variables.end()), &expected,
                           window_options, &summary)
                  .ok());
  // The core variables outside T stay where both left them (the server's values).
  EXPECT_LT(LargestDifference(floored.scenario.problem, reference.problem), 1e-6);
  EXPECT_GT(LargestDifference(plain.scenario.problem, reference.problem), 1e-3);
}

// A recentering inside the step keeps Λ_T, so the live solve's floored prior is
// refreshed without a new floor: it must be exactly what flooring the recentered
// marginal gives (the same Λ', g on the informed coordinates, the new point).
TEST(DeviceSolverTest, TheFlooredPriorAfterARecenteringIsTheFloorOfTheRecenteredMarginal) {
  constexpr double kFloor = 0.3;
  DeviceSolverOptions options;
  options.relinearize_core_after_summary = false;
  options.relinearize_rotation_rad = 10.0;  // nothing in full after the answer
  options.inline_relinearization = InlineRelinearization::kRecenter;
  options.condensed_prior_floor = kFloor;
  SolverOnScenario recentering(options);
  ASSERT_TRUE(recentering.solver.has_core());
  const LinearizedMarginal before = recentering.solver.live_prior();
  LinearizedMarginal floor_before;
  ASSERT_TRUE(FloorMarginalOnAllDirections(recentering.solver.condensed_prior(), kFloor,
                                           &floor_before));
  ASSERT_GT((floor_before.information - recentering.solver.condensed_prior().information)
                .cwiseAbs()
                .maxCoeff(),
            1e-6);  // the floor raises some direction
  recentering.Solve();
  ASSERT_GE(recentering.solver.relinearizations(), 1);  // recentered inside the step
  ASSERT_TRUE(recentering.solver.has_core());
  const LinearizedMarginal& condensed = recentering.solver.condensed_prior();
  EXPECT_EQ(condensed.keys, before.keys);
  LinearizedMarginal expected;
  ASSERT_TRUE(FloorMarginalOnAllDirections(condensed, kFloor, &expected));
  const LinearizedMarginal& live = recentering.solver.live_prior();
  EXPECT_EQ(live.keys, expected.keys);
  EXPECT_EQ(live.types, expected.types);
  EXPECT_EQ(live.information, expected.information);
  EXPECT_EQ(live.gradient, expected.gradient);
  EXPECT_EQ(live.linearization_point, expected.linearization_point);
  // The recentering moved the point and the linear term, not the curvature.
  EXPECT_EQ(live.information, before.information);
  EXPECT_GT((live.gradient - before.gradient).cwiseAbs().maxCoeff(), 1e-9);
  EXPECT_GT((live.linearization_point - before.linearization_point).cwiseAbs().maxCoeff(),
            1e-9);
}

}  // namespace
}  // namespace csslam
