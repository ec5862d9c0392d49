// Devices that map together: with zero lag and zero server time, every device of a
// shared map reproduces the joint batch optimum (all devices' measurements up to the
// step, the inter-device edges among them) in its own frame, to solver tolerance; on
// their own (separate sessions) they do not once an inter-device edge has tied them.

#include <cstdio>

#include <gtest/gtest.h>

#include "datasets/multi_device.h"
#include "datasets/synthetic.h"
#include "estimator/joint_ground_truth.h"
#include "offload/map_experiment.h"

namespace csslam {
namespace {

struct Case {
  const char* name;
  bool three_d;
  int devices;
  const char* config;
};

class MapExactnessTest : public ::testing::TestWithParam<Case> {};

TEST_P(MapExactnessTest, EveryDeviceReproducesTheJointOptimumInItsFrame) {
  const Case& c = GetParam();
  PoseGraph graph;
  if (c.three_d) {
    Grid3dOptions options;
    options.poses = 300;
    options.seed = 5;
    options.grid_size = 3;
    graph = GenerateGrid3d(options);
  } else {
    ManhattanOptions options;
    options.poses = 400;
    options.seed = 5;
    options.grid_size = 6;  // many revisits: loop closures across the segments
    graph = GenerateManhattan(options);
  }
  MultiDeviceGraph split;
  ASSERT_TRUE(SplitGraph(graph, c.devices, &split).ok());
  ASSERT_GT(split.inter_device.size(), static_cast<size_t>(c.devices));
  constexpr int kPosesPerStep = 5;
  PseudoGroundTruthOptions truth_options;
  truth_options.poses_per_step = kPosesPerStep;
  std::vector<PseudoGroundTruth> truth;
  const Status computed = ComputeJointGroundTruth(split, truth_options, &truth);
  ASSERT_TRUE(computed.ok()) << computed.message();

  Configuration configuration;
  ASSERT_TRUE(ParseConfiguration(c.config, &configuration).ok());
  ExperimentOptions options;
  options.separator_size = 20;  // a history from the fifth step on
  options.device.iterations_per_step = 50;
  options.server.max_iterations = 200;
  options.server.function_tolerance = 1e-15;
  options.simulation.comm_lag_s = 0.0;
  options.simulation.fixed_server_time = true;
  options.simulation.server_time_s = 0.0;
  MapExperimentResult result;
  const Status run = RunMapExperiment(split, truth, configuration, options, kPosesPerStep,
                                      /*alone=*/true, {}, &result);
  ASSERT_TRUE(run.ok()) << run.message();
  EXPECT_GE(result.map.ties, 1);
  EXPECT_EQ(result.map.summary_failures, 0);
  double worst_alone = 0.0;
  for (int d = 0; d < c.devices; ++d) {
    SCOPED_TRACE(d);
    const RunMetrics& together = result.together[d];
    EXPECT_EQ(together.steps_answered, static_cast<int>(truth[d].new_pose_values.size()));
    EXPECT_EQ(together.summaries_rejected, 0);
    for (const auto& [reason, count] : together.rejection_reasons) {
      ADD_FAILURE() << count << " summaries rejected: " << reason;
    }
    EXPECT_LT(together.translation_error_m.max, 1e-4);
    EXPECT_LT(together.rotation_error_rad.max, 1e-5);
    worst_alone = std::max(worst_alone, result.alone[d].translation_error_m.max);
    std::printf("%s device %d: max translation error %.3g m together, %.3g m alone\n", c.name,
                d, together.translation_error_m.max, result.alone[d].translation_error_m.max);
  }
  EXPECT_GT(worst_alone, 1e-2) << "separate sessions should miss what the others saw";
}

// With lag, +lc's packages reach across devices: a new step of one device closing on
// another's history gets that history's poses (ForeignKey) and prior before the next
// summary, and none is refused.
TEST(MapLoopClosureTest, PackagesCarryOtherDevicesHistory) {
  ManhattanOptions generated;
  generated.poses = 400;
  generated.seed = 5;
  generated.grid_size = 6;
  MultiDeviceGraph split;
  ASSERT_TRUE(SplitGraph(GenerateManhattan(generated), 2, &split).ok());
  PseudoGroundTruthOptions truth_options;
  truth_options.poses_per_step = 5;
  std::vector<PseudoGroundTruth> truth;
  ASSERT_TRUE(ComputeJointGroundTruth(split, truth_options, &truth).ok());
  ExperimentOptions options;
  options.separator_size = 20;
  // Room for the packages' poses: at the default 4 W a device this small marginalizes
  // poses locally that a summary computed meanwhile still names (missing separators).
  options.device.max_variables = 400;
  options.simulation.fixed_server_time = true;
  options.simulation.server_time_s = 0.085;
  RunMetrics temporal[2], with_lc[2];
  for (const char* name : {"temporal", "temporal+lc"}) {
    Configuration configuration;
    ASSERT_TRUE(ParseConfiguration(name, &configuration).ok());
    MapExperimentResult result;
    ASSERT_TRUE(RunMapExperiment(split, truth, configuration, options, 5, false, {}, &result)
                    .ok());
    for (int d = 0; d < 2; ++d) {
      (configuration.early_loop_closure ? with_lc : temporal)[d] = result.together[d];
    }
  }
  for (int d = 0; d < 2; ++d) {
    SCOPED_TRACE(d);
    EXPECT_GT(with_lc[d].packages_applied, 0);
    EXPECT_EQ(with_lc[d].summaries_rejected, 0);
    for (const auto& [reason, count] : with_lc[d].rejection_reasons) {
      ADD_FAILURE() << count << " rejected: " << reason;
    }
    std::printf("device %d: mean translation error %.3f m temporal, %.3f m temporal+lc "
                "(%d packages)\n",
                d, temporal[d].translation_error_m.mean, with_lc[d].translation_error_m.mean,
                with_lc[d].packages_applied);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, MapExactnessTest,
    ::testing::Values(Case{"se2_two_devices", false, 2, "temporal"},
                      Case{"se2_three_devices", false, 3, "temporal"},
                      Case{"se2_four_devices_spatial", false, 4, "spatial"},
                      Case{"se2_three_devices_lc", false, 3, "temporal+lc"},
                      Case{"se3_two_devices", true, 2, "temporal"}),
    [](const auto& info) { return std::string(info.param.name); });

}  // namespace
}  // namespace csslam
