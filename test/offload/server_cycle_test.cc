// The server's warm-started cycles on an M3500 prefix with loop closures: they reach
// the batch optimum (the pseudo ground truth: another problem, solved step by step to
// tight tolerance), end on a tolerance rather than the iteration budget, and with the
// default trust region take far fewer iterations than from Ceres' default radius to
// the same costs. Iteration counts only, no timings.

#include <algorithm>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "test/m3500_prefix.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kPoses = 1500;  // 150 steps, M3500's first loop closures included
constexpr int kStepsPerCycle = 4;

struct CycleTrace {
  std::vector<int> iterations;
  std::vector<double> costs;
  int reused_factors = 0;
};

CycleTrace RunCycles(const std::vector<StepMessage>& messages, Server* server) {
  CycleTrace trace;
  for (size_t k = 0; k < messages.size(); ++k) {
    server->Receive(messages[k]);
    if ((k + 1) % kStepsPerCycle != 0 && k + 1 != messages.size()) continue;
    ServerCycleSummary cycle;
    server->RunCycle(&cycle);
    EXPECT_TRUE(cycle.error.empty()) << cycle.error;
    // Every step is computed with a fresh factor or the one before (the confirming step).
    EXPECT_EQ(cycle.iterations, cycle.factorizations + cycle.reused_factors);
    trace.reused_factors += cycle.reused_factors;
    trace.iterations.push_back(cycle.iterations);
    trace.costs.push_back(cycle.final_cost);
  }
  return trace;
}

TEST(ServerCycleTest, WarmStartedCyclesReachTheBatchOptimumInFewIterations) {
  M3500Prefix prefix;
  ASSERT_TRUE(prefix.Load(kPoses));
  DeviceOptions device_options;
  device_options.window_size = 50;
  Device device(VariableType::kPose2, device_options);
  std::vector<StepMessage> messages;
  for (const Step& step : prefix.steps) messages.push_back(device.AddStep(step));

  ServerOptions tuned;
  tuned.separator_size = 50;
  ServerOptions ceres_default = tuned;
  ceres_default.initial_trust_region_radius = 1e4;
  Server server(VariableType::kPose2, tuned);
  Server reference(VariableType::kPose2, ceres_default);
  const CycleTrace ours = RunCycles(messages, &server);
  const CycleTrace theirs = RunCycles(messages, &reference);

  ASSERT_EQ(ours.costs.size(), theirs.costs.size());
  int our_total = 0;
  int their_total = 0;
  for (size_t c = 0; c < ours.costs.size(); ++c) {
    EXPECT_LT(ours.iterations[c], tuned.max_iterations) << "cycle " << c;
    // The same optimum each cycle (both runs warm-start from their own last one).
    EXPECT_NEAR(ours.costs[c], theirs.costs[c], 1e-6 * theirs.costs[c]) << "cycle " << c;
    our_total += ours.iterations[c];
    their_total += theirs.iterations[c];
  }
  EXPECT_LT(2 * our_total, their_total);
  EXPECT_GT(ours.reused_factors, 0);

  // The last cycle has every step: the batch optimum of the whole prefix.
  double max_difference = 0.0;
  for (const auto& [key, value] : prefix.truth.final_values) {
    ASSERT_TRUE(server.problem().HasVariable(key)) << key;
    max_difference = std::max(
        max_difference, (server.problem().Value(key).head<2>() - value.head<2>()).norm());
  }
  EXPECT_LT(max_difference, 1e-4);
}

// A catch-up cycle (summarize = false) integrates and solves but builds no summary;
// the next cycle summarizes everything as usual.
TEST(ServerCycleTest, CycleWithoutSummaryStillIntegratesAndSolves) {
  M3500Prefix prefix;
  ASSERT_TRUE(prefix.Load(300));
  DeviceOptions device_options;
  device_options.window_size = 50;
  Device device(VariableType::kPose2, device_options);
  ServerOptions options;
  options.separator_size = 50;
  Server server(VariableType::kPose2, options);
  for (int k = 0; k < 20; ++k) server.Receive(device.AddStep(prefix.steps[k]));
  ServerCycleSummary cycle;
  EXPECT_FALSE(server.RunCycle(&cycle, /*publish=*/true, /*summarize=*/false).has_value());
  EXPECT_TRUE(cycle.error.empty()) << cycle.error;
  EXPECT_EQ(cycle.steps_integrated, 20);
  EXPECT_GT(cycle.iterations, 0);
  EXPECT_EQ(server.last_step(), 19);
  EXPECT_EQ(server.problem().NumVariables(), 200);

  for (int k = 20; k < 30; ++k) server.Receive(device.AddStep(prefix.steps[k]));
  const std::optional<SummaryMessage> summary = server.RunCycle(&cycle);
  ASSERT_TRUE(summary.has_value()) << cycle.error;
  EXPECT_EQ(summary->server_step, 29);
  EXPECT_EQ(static_cast<int>(summary->separators.size()), 50);
  EXPECT_GT(summary->marginal.information.rows(), 0);
}

TEST(ServerCycleTest, RejectsATrustRegionThatIsNotPositiveAndFinite) {
  std::string error;
  ServerOptions options;
  EXPECT_TRUE(options.IsValid(&error)) << error;
  for (const double radius : {0.0, -1.0, std::numeric_limits<double>::infinity(),
                              std::numeric_limits<double>::quiet_NaN()}) {
    options.initial_trust_region_radius = radius;
    EXPECT_FALSE(options.IsValid(&error)) << radius;
    EXPECT_NE(error.find("initial_trust_region_radius"), std::string::npos);
  }
}

TEST(ServerCycleTest, RejectsAFunctionToleranceThatIsNegativeOrNaN) {
  std::string error;
  ServerOptions options;
  for (const double tolerance : {-1e-10, std::numeric_limits<double>::quiet_NaN()}) {
    options.function_tolerance = tolerance;
    EXPECT_FALSE(options.IsValid(&error)) << tolerance;
    EXPECT_NE(error.find("function_tolerance"), std::string::npos);
  }
  options.function_tolerance = 0.0;
  EXPECT_TRUE(options.IsValid(&error)) << error;
}

}  // namespace
}  // namespace csslam
