// On M3500 itself, with zero lag and zero server time, the temporal device reproduces
// the pseudo ground truth to solver tolerance, which it can only do because the prior
// carries the marginal's linear term (DESIGN.md, "Summaries").

#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/experiment.h"

namespace csslam {
namespace {

class M3500ExactnessTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    PoseGraph full;
    ASSERT_TRUE(ReadG2o(std::string(CSSLAM_DATA_DIR) + "/manhattan.g2o", G2oReadOptions(),
                        &full)
                    .ok());
    // The first 1500 poses: the stream's prefix, with M3500's loop closures.
    graph_ = full.Prefix(1500);
    steps_ = MakeSteps(graph_, 10);
    PseudoGroundTruthOptions options;
    ASSERT_TRUE(ComputePseudoGroundTruth(graph_, options, &truth_).ok());
  }

  static RunMetrics RunTemporal(bool include_linear_term) {
    Configuration configuration;
    EXPECT_TRUE(ParseConfiguration("temporal", &configuration).ok());
    ExperimentOptions options;
    options.device_iterations = 50;
    options.server_iterations = 200;
    options.server_function_tolerance = 1e-15;
    options.include_linear_term = include_linear_term;
    options.simulation.comm_lag_s = 0.0;
    options.simulation.fixed_server_time = true;
    options.simulation.server_time_s = 0.0;
    RunMetrics metrics;
    SimulationResult result;
    EXPECT_TRUE(RunExperiment(graph_.pose_type(), steps_, truth_, configuration, options, {},
                              &metrics, &result)
                    .ok());
    return metrics;
  }

  static PoseGraph graph_;
  static std::vector<Step> steps_;
  static PseudoGroundTruth truth_;
};

PoseGraph M3500ExactnessTest::graph_;
std::vector<Step> M3500ExactnessTest::steps_;
PseudoGroundTruth M3500ExactnessTest::truth_;

TEST_F(M3500ExactnessTest, TemporalWithTheExactMarginalReproducesThePseudoGroundTruth) {
  const RunMetrics exact = RunTemporal(true);
  EXPECT_EQ(exact.steps_answered, 150);
  EXPECT_EQ(exact.summaries_rejected, 0);
  EXPECT_LT(exact.translation_error_m.mean, 1e-4);
  EXPECT_LT(exact.translation_error_m.max, 1e-3);
  EXPECT_LT(exact.rotation_error_rad.max, 1e-4);

  const RunMetrics without_g = RunTemporal(false);
  std::printf("M3500 prefix, zero lag/time: mean translation error %.3g m with g, %.3g m "
              "without\n",
              exact.translation_error_m.mean, without_g.translation_error_m.mean);
  EXPECT_GT(without_g.translation_error_m.mean, 100 * exact.translation_error_m.mean)
      << "without the linear term the device should not match the batch optimum";
}

}  // namespace
}  // namespace csslam
