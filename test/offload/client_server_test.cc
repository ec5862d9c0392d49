// The client-server core end to end in the simulated runtime: with zero lag and zero
// server time the device reproduces the pseudo ground truth (only possible when the
// prior carries the marginal's linear term); bad summaries are rejected and counted.

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/experiment.h"
#include "offload/server.h"

namespace csslam {
namespace {

struct Scenario {
  PoseGraph graph;
  std::vector<Step> steps;
  PseudoGroundTruth truth;
};

Scenario MakeScenario(VariableType type, int poses) {
  Scenario s;
  if (type == VariableType::kPose2) {
    ManhattanOptions options;
    options.poses = poses;
    options.seed = 5;
    options.grid_size = 6;  // many revisits: loop closures into the history
    s.graph = GenerateManhattan(options);
  } else {
    Grid3dOptions options;
    options.poses = poses;
    options.seed = 5;
    options.grid_size = 3;
    s.graph = GenerateGrid3d(options);
  }
  s.steps = MakeSteps(s.graph, 5);
  PseudoGroundTruthOptions options;
  options.poses_per_step = 5;
  EXPECT_TRUE(ComputePseudoGroundTruth(s.graph, options, &s.truth).ok());
  return s;
}

ExperimentOptions ExactOptions(int separator_size) {
  ExperimentOptions options;
  options.separator_size = separator_size;
  options.device.iterations_per_step = 100;
  options.server.max_iterations = 200;
  options.server.function_tolerance = 1e-16;
  options.simulation.comm_lag_s = 0.0;
  options.simulation.fixed_server_time = true;
  options.simulation.server_time_s = 0.0;
  return options;
}

RunMetrics RunConfig(const Scenario& s, const std::string& config,
               const ExperimentOptions& options, SimulationResult* result = nullptr) {
  Configuration configuration;
  EXPECT_TRUE(ParseConfiguration(config, &configuration).ok());
  RunMetrics metrics;
  SimulationResult local;
  const Status status =
      RunExperiment(s.graph.pose_type(), s.steps, s.truth, configuration, options, {},
                    &metrics, result != nullptr ? result : &local);
  EXPECT_TRUE(status.ok()) << status.message();
  return metrics;
}

class ExactnessTest : public ::testing::TestWithParam<VariableType> {};

TEST_P(ExactnessTest, TemporalAndSpatialReproduceThePseudoGroundTruthWithoutDelay) {
  const Scenario s = MakeScenario(GetParam(), 150);
  for (const char* config : {"temporal", "spatial"}) {
    const RunMetrics m = RunConfig(s, config, ExactOptions(20));
    EXPECT_EQ(m.steps_answered, static_cast<int>(s.steps.size())) << config;
    EXPECT_EQ(m.summaries_rejected, 0) << config;
    EXPECT_GT(m.summaries_applied, 20) << config;
    EXPECT_LT(m.translation_error_m.max, 1e-7) << config;
    EXPECT_LT(m.rotation_error_rad.max, 3e-8) << config;
    std::printf("%s %s: max translation error %.2e m, rotation %.2e rad\n",
                VariableTypeName(GetParam()), config, m.translation_error_m.max,
                m.rotation_error_rad.max);
  }
}

TEST_P(ExactnessTest, WindowAsLargeAsTheDatasetIsTheBatchSolution) {
  const Scenario s = MakeScenario(GetParam(), 120);
  const RunMetrics m = RunConfig(s, "fixed-lag", ExactOptions(1000));
  EXPECT_LT(m.translation_error_m.max, 1e-5);
  EXPECT_LT(m.rotation_error_rad.max, 1e-6);
}

TEST_P(ExactnessTest, FixedLagDriftsWhereTheMarginalDoesNot) {
  const Scenario s = MakeScenario(GetParam(), 150);
  const RunMetrics fixed_lag = RunConfig(s, "fixed-lag", ExactOptions(20));
  const RunMetrics temporal = RunConfig(s, "temporal", ExactOptions(20));
  EXPECT_LE(fixed_lag.device_variables.max, 2 * 20 + 5);
  EXPECT_GT(fixed_lag.translation_error_m.mean, 100 * temporal.translation_error_m.mean);
}

TEST(DeterminismTest, SameRunTwiceGivesIdenticalMetrics) {
  const Scenario s = MakeScenario(VariableType::kPose2, 120);
  ExperimentOptions options = ExactOptions(20);
  options.simulation.comm_lag_s = 0.01;
  options.simulation.server_time_s = 0.05;
  options.device.iterations_per_step = 5;
  const RunMetrics a = RunConfig(s, "temporal", options);
  const RunMetrics b = RunConfig(s, "temporal", options);
  EXPECT_EQ(a.translation_error_m.mean, b.translation_error_m.mean);
  EXPECT_EQ(a.rotation_error_rad.max, b.rotation_error_rad.max);
  EXPECT_EQ(a.message_floats_total, b.message_floats_total);
  EXPECT_EQ(a.summaries_applied, b.summaries_applied);
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, ExactnessTest,
                         ::testing::Values(VariableType::kPose2, VariableType::kPose3),
                         [](const auto& info) {
                           return std::string(VariableTypeName(info.param));
                         });

TEST(ConfigurationTest, ParsesTheContractNames) {
  Configuration c;
  EXPECT_TRUE(ParseConfiguration("fixed-lag", &c).ok());
  EXPECT_FALSE(c.uses_server);
  EXPECT_TRUE(ParseConfiguration("spatial", &c).ok());
  EXPECT_EQ(c.policy, SeparatorPolicy::kSpatial);
  EXPECT_FALSE(ParseConfiguration("baseline+lc", &c).ok());
  EXPECT_FALSE(ParseConfiguration("temporal+x", &c).ok());
  const Status s = ParseConfiguration("warp", &c);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("unknown configuration 'warp'"), std::string::npos);
}

// +s names the sparsification method, one enum from the name to the server's options.
TEST(ConfigurationTest, SparsificationSuffixSetsTheServersMethod) {
  const auto method = [](const std::string& name) {
    Configuration c;
    EXPECT_TRUE(ParseConfiguration(name, &c).ok()) << name;
    ServerOptions options;
    options.sparsification = SparsificationMethod::kChowLiuTree;  // overwritten
    ApplyConfiguration(c, &options);
    EXPECT_EQ(options.sparsification, c.sparsification) << name;
    return options.sparsification;
  };
  EXPECT_FALSE(method("temporal+lc").has_value());
  EXPECT_EQ(method("temporal+s"), SparsificationMethod::kGlobalPriors);  // the best measured
  EXPECT_EQ(method("spatial+s:gp+lc"), SparsificationMethod::kGlobalPriors);
  EXPECT_EQ(method("temporal+s:clt"), SparsificationMethod::kChowLiuTree);
  Configuration c;
  EXPECT_FALSE(ParseConfiguration("temporal+s+s:clt", &c).ok());
  // Plain +s only chooses by what is sparsified.
  const auto by_manifold = [](const std::string& name) {
    Configuration c;
    EXPECT_TRUE(ParseConfiguration(name, &c).ok()) << name;
    ServerOptions options;
    ApplyConfiguration(c, &options);
    return options.sparsification_by_manifold;
  };
  EXPECT_TRUE(by_manifold("temporal+s"));
  EXPECT_TRUE(by_manifold("spatial+s+lc"));
  EXPECT_FALSE(by_manifold("temporal+s:gp"));
  EXPECT_FALSE(by_manifold("temporal+s:clt+lc"));
  EXPECT_FALSE(by_manifold("temporal+lc"));
}

// Plain +s: the Chow-Liu tree for a marginal on SE(3) poses only, Global Priors for an
// SE(2) one or one with landmarks; an explicit method is kept whatever the marginal.
TEST(SummarySparsificationMethodTest, PlainPlusSChoosesByWhatIsSparsified) {
  LinearizedMarginal se3, se2, with_landmark;
  se3.types = {VariableType::kPose3, VariableType::kPose3};
  se2.types = {VariableType::kPose2, VariableType::kPose2};
  with_landmark.types = {VariableType::kPose3, VariableType::kPoint3};
  ServerOptions options;
  options.sparsification = SparsificationMethod::kGlobalPriors;
  options.sparsification_by_manifold = true;
  EXPECT_EQ(SummarySparsificationMethod(options, se3), SparsificationMethod::kChowLiuTree);
  EXPECT_EQ(SummarySparsificationMethod(options, se2), SparsificationMethod::kGlobalPriors);
  EXPECT_EQ(SummarySparsificationMethod(options, with_landmark),
            SparsificationMethod::kGlobalPriors);
  options.sparsification_by_manifold = false;
  EXPECT_EQ(SummarySparsificationMethod(options, se3), SparsificationMethod::kGlobalPriors);
  options.sparsification = SparsificationMethod::kChowLiuTree;
  EXPECT_EQ(SummarySparsificationMethod(options, se2), SparsificationMethod::kChowLiuTree);
}

}  // namespace
}  // namespace csslam
