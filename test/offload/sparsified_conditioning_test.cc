// Spatial sparsified summaries (+s, Global Priors) leave the device's window
// well-conditioned. On M3500 the history of a spatial summary often splits into pieces
// the gauge does not reach, so the marginal Λ is singular; each unary piece keeps its
// full slope g_i but only ε·max(diag Λ) of curvature along those directions, and with
// ε = 1e-9 the pieces' own minima lay kilometres away: the device's solves then spent
// their whole iteration budget on rejected km-long steps (ServerOptions::
// summary_sparsification). This runs an M3500 prefix through spatial+s+lc with both ε.

#include <gtest/gtest.h>

#include "test/m3500_prefix.h"

namespace csslam {
namespace {

struct Outcome {
  int budget_exhausted = 0;  // steps whose solve used every iteration
  double mean_translation_m = 0.0;
};

class SparsifiedConditioningTest : public ::testing::Test {
 protected:
  // 70 steps: the first spatial summaries whose history floats (steps 38-60).
  static void SetUpTestSuite() { ASSERT_TRUE(prefix_.Load(700)); }

  static Outcome Run(double relative_regularization) {
    ExperimentOptions options;  // the benchmark's settings: W = 300, 10 iterations
    options.server.summary_sparsification.relative_regularization = relative_regularization;
    options.simulation.fixed_server_time = true;
    options.simulation.server_time_s = 0.085;
    const RunMetrics metrics = prefix_.Run("spatial+s+lc", options);
    Outcome outcome;
    for (const StepError& step : metrics.per_step) {
      if (step.linear_solves >= options.device.iterations_per_step) ++outcome.budget_exhausted;
    }
    outcome.mean_translation_m = metrics.translation_error_m.mean;
    return outcome;
  }

  static M3500Prefix prefix_;
};

M3500Prefix SparsifiedConditioningTest::prefix_;

TEST_F(SparsifiedConditioningTest, TheSummaryFloorKeepsSolvesInsideTheirBudget) {
  const Outcome floor = Run(ServerOptions().summary_sparsification.relative_regularization);
  const Outcome bare = Run(1e-9);
  // The failure this guards against is visible with the bare regularization ...
  EXPECT_GE(bare.budget_exhausted, 3);  // 5 on this build
  // ... and gone with the summaries' floor, at no cost in accuracy.
  EXPECT_EQ(floor.budget_exhausted, 0);
  EXPECT_LE(floor.mean_translation_m, bare.mean_translation_m * 1.05);
  RecordProperty("budget_exhausted_bare", bare.budget_exhausted);
}

}  // namespace
}  // namespace csslam
