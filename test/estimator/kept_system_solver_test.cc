// KeptSystemSolver against Ceres' batch solve (an independent implementation of the
// same Levenberg-Marquardt problem): the same optimum on SE(2) and SE(3) data, from
// odometry and warm-started as a stream grows; its kept symbolic analysis is reused
// while the problem's pattern holds and redone when it grows; bad options are refused.

#include <algorithm>
#include <iterator>
#include <limits>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/batch_solver.h"
#include "estimator/kept_system_solver.h"
#include "estimator/marginalization.h"

namespace csslam {
namespace {

PoseGraph Load(const std::string& file, int poses) {
  PoseGraph full;
  const Status read =
      ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + file, G2oReadOptions(), &full);
  EXPECT_TRUE(read.ok()) << read.message();
  return poses > 0 ? full.Prefix(poses) : full;
}

// The graph's problem, gauge on its first pose, values from the file.
void Fill(const PoseGraph& graph, BatchSolver* solver) {
  for (const auto& [key, vertex] : graph.vertices) solver->AddPose(key, vertex.type, vertex.value);
  for (const Edge& edge : graph.edges) solver->AddEdge(edge);
}

struct Case {
  const char* file;
  int poses;
};

class KeptSystemSolverTest : public ::testing::TestWithParam<Case> {};

TEST_P(KeptSystemSolverTest, ReachesCeresOptimumFromTheFileValues) {
  const PoseGraph graph = Load(GetParam().file, GetParam().poses);
  BatchSolverOptions tight;
  BatchSolver reference(tight);
  Fill(graph, &reference);
  const BatchSolverSummary ceres = reference.Solve();
  ASSERT_TRUE(ceres.usable) << ceres.termination;

  BatchSolver ours_problem(tight);  // the same problem, solved by KeptSystemSolver
  Fill(graph, &ours_problem);
  KeptSystemSolverOptions options;
  options.max_iterations = 500;
  options.function_tolerance = 1e-14;
  options.initial_trust_region_radius = 1e4;
  KeptSystemSolver solver(options);
  const KeptSystemSolverSummary ours =
      solver.Solve(const_cast<GraphProblem*>(&ours_problem.problem()));
  EXPECT_NEAR(ours.initial_cost, ceres.initial_cost, 1e-9 * ceres.initial_cost);
  EXPECT_NEAR(ours.final_cost, ceres.final_cost, 1e-6 * ceres.final_cost)
      << ours.termination << " after " << ours.iterations;
  EXPECT_NEAR(ours_problem.problem().Cost(), ours.final_cost, 1e-9 * ours.final_cost);
  EXPECT_LT(ours.iterations, options.max_iterations);
  EXPECT_GT(ours.successful_steps, 0);
  EXPECT_EQ(ours.analyses, 1);
  EXPECT_TRUE(ours.usable);
}

INSTANTIATE_TEST_SUITE_P(Datasets, KeptSystemSolverTest,
                         ::testing::Values(Case{"manhattan.g2o", 1000}, Case{"intel.g2o", 0},
                                           Case{"sphere2500.g2o", 500},
                                           Case{"parking-garage.g2o", 0}),
                         [](const auto& info) {
                           std::string name = info.param.file;
                           return name.substr(0, name.find_first_of(".-"));
                         });

// A stream grown step by step and re-solved warm-started each time: the analysis is
// redone when the pattern grows and kept when it does not; every solve ends at the
// optimum Ceres finds for the same prefix from the same start.
TEST(KeptSystemSolverStreamTest, WarmStartedGrowingSolvesMatchCeres) {
  const PoseGraph graph = Load("manhattan.g2o", 600);
  const std::vector<Step> steps = MakeSteps(graph, 10);
  BatchSolverOptions ceres_options;
  ceres_options.max_iterations = 20;
  ceres_options.function_tolerance = 1e-12;
  ceres_options.initial_trust_region_radius = 1e12;
  BatchSolver ours(ceres_options);
  BatchSolver reference(ceres_options);
  KeptSystemSolverOptions options;
  options.function_tolerance = 1e-12;
  KeptSystemSolver solver(options);
  GraphProblem* problem = const_cast<GraphProblem*>(&ours.problem());
  int reused = 0;
  int factorizations = 0;
  int iterations = 0;
  for (size_t k = 0; k < steps.size(); ++k) {
    ours.AddStep(steps[k], graph.pose_type());
    reference.AddStep(steps[k], graph.pose_type());
    if (k % 5 != 4) continue;
    const KeptSystemSolverSummary summary = solver.Solve(problem);
    const BatchSolverSummary ceres = reference.Solve();
    EXPECT_EQ(summary.analyses, 1) << "step " << k;
    // At most one reused factor per fresh one (the confirming step).
    EXPECT_LE(summary.reused_factors, summary.factorizations) << "step " << k;
    reused += summary.reused_factors;
    factorizations += summary.factorizations;
    iterations += summary.iterations;
    EXPECT_NEAR(summary.final_cost, ceres.final_cost, 1e-6 * ceres.final_cost + 1e-9)
        << "step " << k;
    // Nothing new: the pattern holds, no analysis, and nothing left to gain.
    const KeptSystemSolverSummary again = solver.Solve(problem);
    EXPECT_EQ(again.analyses, 0) << "step " << k;
    EXPECT_LE(again.final_cost, summary.final_cost * (1 + 1e-12));
  }
  // The last step of a warm-started solve mostly reuses the factor before it: fewer
  // factorizations than steps.
  EXPECT_GT(reused, 0);
  EXPECT_LT(factorizations, iterations);
}

// Marginal on the kept layout: the marginal of the older poses onto the newer ones
// they touch equals MarginalizeSparse linearizing the older poses' factors afresh, on
// SE(2) and SE(3), for two cuts, and again the same when asked twice.
class KeptSystemSolverMarginalTest : public ::testing::TestWithParam<Case> {};

// The history below `cut` (free variables), the newer variables its factors touch, and
// every factor but the history's.
struct Cut {
  std::vector<Key> history, boundary;
  std::vector<FactorId> factors, excluded;
};
Cut CutAt(const GraphProblem& problem, Key cut) {
  Cut c;
  std::set<FactorId> history_factors;
  std::set<Key> touched;
  for (const Key key : problem.Keys()) {
    if (key >= cut) continue;
    if (!problem.IsConstant(key)) c.history.push_back(key);
    for (const FactorId id : problem.FactorsOf(key)) {
      history_factors.insert(id);
      for (const Key k : problem.FactorKeys(id)) touched.insert(k);
    }
  }
  for (const Key key : touched) {
    if (key >= cut) c.boundary.push_back(key);
  }
  c.factors.assign(history_factors.begin(), history_factors.end());
  const std::vector<FactorId> all = problem.FactorIds();
  std::set_difference(all.begin(), all.end(), c.factors.begin(), c.factors.end(),
                      std::back_inserter(c.excluded));
  return c;
}

TEST_P(KeptSystemSolverMarginalTest, MarginalOnTheKeptLayoutMatchesOneFromTheFactors) {
  const PoseGraph graph = Load(GetParam().file, GetParam().poses);
  BatchSolver holder{BatchSolverOptions()};
  Fill(graph, &holder);
  GraphProblem* problem = const_cast<GraphProblem*>(&holder.problem());
  KeptSystemSolver solver{KeptSystemSolverOptions()};
  solver.Solve(problem);
  for (const int quarters : {3, 2}) {
    const Cut cut = CutAt(*problem, static_cast<Key>(GetParam().poses * quarters / 4));
    ASSERT_GT(cut.boundary.size(), 1u);
    LinearizedMarginal ours;
    ASSERT_TRUE(solver.Marginal(*problem, cut.history, cut.boundary, cut.excluded, &ours).ok());
    LinearizedMarginal reference;
    ASSERT_TRUE(
        MarginalizeSparse(*problem, cut.factors, cut.history, cut.boundary, &reference).ok());
    ASSERT_EQ(ours.keys, reference.keys);
    EXPECT_EQ(ours.types, reference.types);
    EXPECT_EQ(ours.linearization_point, reference.linearization_point);
    const double scale = reference.information.cwiseAbs().maxCoeff();
    EXPECT_LT((ours.information - reference.information).cwiseAbs().maxCoeff(), 1e-9 * scale);
    EXPECT_LT((ours.gradient - reference.gradient).cwiseAbs().maxCoeff(),
              1e-9 * scale + 1e-9 * reference.gradient.cwiseAbs().maxCoeff());
    // Again with the same cut: the same marginal, bit for bit (the kept values are
    // untouched by the first).
    LinearizedMarginal again;
    ASSERT_TRUE(solver.Marginal(*problem, cut.history, cut.boundary, cut.excluded, &again).ok());
    EXPECT_EQ(again.information, ours.information);
    EXPECT_EQ(again.gradient, ours.gradient);
  }

  // Refused: a kept variable also eliminated, one outside the problem, values moved.
  const Cut cut = CutAt(*problem, static_cast<Key>(GetParam().poses * 3 / 4));
  LinearizedMarginal refused;
  std::vector<Key> overlapping = cut.boundary;
  overlapping.push_back(cut.history.back());
  EXPECT_FALSE(solver.Marginal(*problem, cut.history, overlapping, cut.excluded, &refused).ok());
  EXPECT_FALSE(solver.Marginal(*problem, cut.history, {123456789}, cut.excluded, &refused).ok());
  EXPECT_FALSE(solver.Marginal(*problem, cut.history, cut.boundary, {987654321}, &refused).ok());
  Eigen::VectorXd moved = problem->Value(cut.boundary.front());
  moved[0] += 1e-3;
  problem->SetValue(cut.boundary.front(), moved);
  const Status stale = solver.Marginal(*problem, cut.history, cut.boundary, cut.excluded, &refused);
  EXPECT_FALSE(stale.ok());
  EXPECT_NE(stale.message().find("changed since the last Solve"), std::string::npos);
}

INSTANTIATE_TEST_SUITE_P(Datasets, KeptSystemSolverMarginalTest,
                         ::testing::Values(Case{"manhattan.g2o", 800},
                                           Case{"sphere2500.g2o", 400}),
                         [](const auto& info) {
                           std::string name = info.param.file;
                           return name.substr(0, name.find_first_of(".-"));
                         });

// A problem that did not only grow (a variable removed, then added again under its key
// with new storage and factors) is laid out afresh, never read through the old
// storage: the solve is still Ceres'.
TEST(KeptSystemSolverStreamTest, ARemovedAndReaddedVariableRebuildsTheLayout) {
  const PoseGraph graph = Load("manhattan.g2o", 300);
  BatchSolver ours{BatchSolverOptions()};
  BatchSolver reference{BatchSolverOptions()};
  Fill(graph, &ours);
  Fill(graph, &reference);
  GraphProblem* problem = const_cast<GraphProblem*>(&ours.problem());
  GraphProblem* reference_problem = const_cast<GraphProblem*>(&reference.problem());
  KeptSystemSolverOptions options;
  options.max_iterations = 100;
  options.function_tolerance = 1e-14;
  options.initial_trust_region_radius = 1e4;
  KeptSystemSolver solver(options);
  solver.Solve(problem);
  const Key last = graph.vertices.rbegin()->first;
  for (GraphProblem* p : {problem, reference_problem}) {
    const Eigen::VectorXd value = p->Value(last);
    const VariableType type = p->Type(last);
    p->RemoveVariable(last);
    p->AddVariable(last, type, value);
    for (const Edge& edge : graph.edges) {
      if (edge.from == last || edge.to == last) p->AddEdge(edge);
    }
  }
  // (The pattern laid out afresh is the same, so CHOLMOD's analysis may well be kept.)
  const KeptSystemSolverSummary again = solver.Solve(problem);
  const BatchSolverSummary ceres = reference.Solve();
  EXPECT_NEAR(again.final_cost, ceres.final_cost, 1e-6 * ceres.final_cost);
  EXPECT_NEAR(problem->Cost(), again.final_cost, 1e-9 * again.final_cost);
}

// A variable freed between solves (a shared map's gauge when its part is tied to
// another's) gets the columns of the factors laid out while it was constant.
TEST(KeptSystemSolverStreamTest, AFreedConstantVariableRebuildsTheLayout) {
  const PoseGraph graph = Load("manhattan.g2o", 300);
  BatchSolver ours{BatchSolverOptions()};
  BatchSolver reference{BatchSolverOptions()};
  Fill(graph, &ours);
  Fill(graph, &reference);
  const Key second_gauge = 150;
  ours.SetFixed(second_gauge);
  GraphProblem* problem = const_cast<GraphProblem*>(&ours.problem());
  KeptSystemSolverOptions options;
  options.max_iterations = 100;
  options.function_tolerance = 1e-14;
  options.initial_trust_region_radius = 1e4;
  KeptSystemSolver solver(options);
  solver.Solve(problem);
  problem->SetConstant(second_gauge, false);
  const KeptSystemSolverSummary again = solver.Solve(problem);
  const BatchSolverSummary ceres = reference.Solve();
  EXPECT_NEAR(again.final_cost, ceres.final_cost, 1e-6 * ceres.final_cost);
  EXPECT_NEAR(problem->Cost(), again.final_cost, 1e-9 * again.final_cost);
}

// A residual that cannot be evaluated at the start (a NaN value) is no solution: the
// summary says so, and the next solve from finite values is one again.
TEST(KeptSystemSolverStreamTest, ANonFiniteStartIsNotUsable) {
  const PoseGraph graph = Load("manhattan.g2o", 50);
  BatchSolver holder{BatchSolverOptions()};
  Fill(graph, &holder);
  GraphProblem* problem = const_cast<GraphProblem*>(&holder.problem());
  const Key last = graph.vertices.rbegin()->first;
  const Eigen::VectorXd value = problem->Value(last);
  Eigen::VectorXd bad = value;
  bad[0] = std::numeric_limits<double>::quiet_NaN();
  problem->SetValue(last, bad);
  KeptSystemSolver solver{KeptSystemSolverOptions()};
  const KeptSystemSolverSummary failed = solver.Solve(problem);
  EXPECT_FALSE(failed.usable);
  EXPECT_EQ(failed.iterations, 0);
  problem->SetValue(last, value);
  const KeptSystemSolverSummary solved = solver.Solve(problem);
  EXPECT_TRUE(solved.usable) << solved.termination;
  EXPECT_LT(solved.final_cost, solved.initial_cost);
}

TEST(KeptSystemSolverOptionsTest, RefusesBadOptionsNamingThem) {
  std::string error;
  EXPECT_TRUE(KeptSystemSolverOptions().IsValid(&error)) << error;
  KeptSystemSolverOptions options;
  options.max_iterations = -1;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("max_iterations"), std::string::npos);
  options = KeptSystemSolverOptions();
  options.function_tolerance = -1.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("tolerances"), std::string::npos);
  options = KeptSystemSolverOptions();
  options.initial_trust_region_radius = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("initial_trust_region_radius"), std::string::npos);
}

}  // namespace
}  // namespace csslam
