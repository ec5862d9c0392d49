// On M3500 itself, with zero lag and zero server time, the temporal device reproduces
// the pseudo ground truth to solver tolerance, which it can only do because the prior
// carries the marginal's linear term (docs/concepts.md, "Summaries").

#include <cstdio>

#include <gtest/gtest.h>

#include "test/m3500_prefix.h"

namespace csslam {
namespace {

class M3500ExactnessTest : public ::testing::Test {
 protected:
  // The first 1500 poses: the stream's prefix, with M3500's loop closures.
  static void SetUpTestSuite() { ASSERT_TRUE(prefix_.Load(1500)); }

  static RunMetrics RunTemporal(bool include_linear_term) {
    ExperimentOptions options;
    options.device.iterations_per_step = 50;
    options.server.max_iterations = 200;
    options.server.function_tolerance = 1e-15;
    options.server.include_linear_term = include_linear_term;
    options.simulation.comm_lag_s = 0.0;
    options.simulation.fixed_server_time = true;
    options.simulation.server_time_s = 0.0;
    return prefix_.Run("temporal", options);
  }

  static M3500Prefix prefix_;
};

M3500Prefix M3500ExactnessTest::prefix_;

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
