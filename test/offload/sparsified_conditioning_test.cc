// Spatial sparsified summaries (+s:gp, Global Priors: plain +s on SE(2) and landmark
// boundaries) leave the device's window
// well-conditioned. On M3500 the history of a spatial summary often splits into pieces
// the gauge does not reach, so the marginal Λ is singular; each unary piece keeps its
// full slope g_i but only ε·max(diag Λ) of curvature along those directions, and with
// ε = 1e-9 the pieces' own minima lay kilometres away: the device's solves then spent
// their whole iteration budget on rejected km-long steps (ServerOptions::
// summary_sparsification). This runs an M3500 prefix through spatial+s:gp+lc with both ε,
// and a parking-garage prefix with SE(2)'s ε and SE(3)'s: a rigid rotation of a 3D
// window is weak in Λ and moves its far poses by metres, so 3D needs a larger ε.

#include <gtest/gtest.h>

#include "test/m3500_prefix.h"

namespace csslam {
namespace {

struct Outcome {
  int budget_exhausted = 0;  // steps whose solve used every iteration
  double mean_translation_m = 0.0;
};

Outcome RunSpatialSparsified(const M3500Prefix& prefix, double relative_regularization) {
  ExperimentOptions options;  // the benchmark's settings: W = 300, 10 iterations
  options.server.summary_sparsification = SparsificationOptions{relative_regularization};
  options.simulation.fixed_server_time = true;
  options.simulation.server_time_s = 0.085;
  const RunMetrics metrics = prefix.Run("spatial+s:gp+lc", options);
  Outcome outcome;
  for (const StepError& step : metrics.per_step) {
    if (step.linear_solves >= options.device.iterations_per_step) ++outcome.budget_exhausted;
  }
  outcome.mean_translation_m = metrics.translation_error_m.mean;
  return outcome;
}

double DefaultRegularization(VariableType type) {
  return SummarySparsification(ServerOptions(), type).relative_regularization;
}

TEST(SummarySparsificationTest, TheDefaultDependsOnTheManifoldAndAnOptionOverridesIt) {
  EXPECT_EQ(DefaultRegularization(VariableType::kPose2), 1e-5);
  EXPECT_EQ(DefaultRegularization(VariableType::kPose3), 1e-4);
  ServerOptions options;
  options.summary_sparsification = SparsificationOptions{3e-7};
  EXPECT_EQ(SummarySparsification(options, VariableType::kPose3).relative_regularization, 3e-7);
  std::string error;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  options.summary_sparsification = SparsificationOptions{-1.0};
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("summary_sparsification"), std::string::npos) << error;
}

class SparsifiedConditioningTest : public ::testing::Test {
 protected:
  // 70 steps: M3500's first spatial summaries whose history floats (steps 38-60);
  // parking-garage's first loop closure (steps 59-64).
  static void SetUpTestSuite() {
    ASSERT_TRUE(m3500_.Load(700));
    ASSERT_TRUE(garage_.Load(700, "parking-garage.g2o"));
  }

  static M3500Prefix m3500_;
  static M3500Prefix garage_;
};

M3500Prefix SparsifiedConditioningTest::m3500_;
M3500Prefix SparsifiedConditioningTest::garage_;

TEST_F(SparsifiedConditioningTest, TheSummaryFloorKeepsSolvesInsideTheirBudget) {
  const Outcome floor = RunSpatialSparsified(m3500_, DefaultRegularization(VariableType::kPose2));
  const Outcome bare = RunSpatialSparsified(m3500_, 1e-9);
  // The failure this guards against is visible with the bare regularization ...
  EXPECT_GE(bare.budget_exhausted, 3);  // 5 on this build
  // ... and gone with the summaries' floor, at no cost in accuracy.
  EXPECT_EQ(floor.budget_exhausted, 0);
  EXPECT_LE(floor.mean_translation_m, bare.mean_translation_m * 1.05);
  RecordProperty("budget_exhausted_bare", bare.budget_exhausted);
}

TEST_F(SparsifiedConditioningTest, TheSE3FloorKeepsAGarageLoopClosureInsideTheBudget) {
  const Outcome floor = RunSpatialSparsified(garage_, DefaultRegularization(VariableType::kPose3));
  const Outcome planar = RunSpatialSparsified(garage_, DefaultRegularization(VariableType::kPose2));
  // SE(2)'s ε: the four solves after the first loop closure use every iteration and
  // end 0.7-18 m off ...
  EXPECT_GE(planar.budget_exhausted, 3);
  // ... SE(3)'s: none does, and the prefix is far more accurate.
  EXPECT_EQ(floor.budget_exhausted, 0);
  EXPECT_LT(floor.mean_translation_m, 0.5 * planar.mean_translation_m);
  RecordProperty("budget_exhausted_planar", planar.budget_exhausted);
}

}  // namespace
}  // namespace csslam
