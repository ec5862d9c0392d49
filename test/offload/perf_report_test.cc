// The figures `csslam_bench --perf` prints of the device's step times (mean, median,
// p99, max), against values worked out by hand, and RunPerfStream's per-step record on
// a bundled 3D graph.

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "offload/configuration.h"
#include "offload/perf_report.h"

namespace csslam {
namespace {

TEST(PerfReportTest, StepFiguresOfAKnownSample) {
  // 1, 2, ..., 200 ms in a shuffled order: mean 100.5, nearest-rank median the 100th
  // value, p99 the 198th, max 200.
  std::vector<double> steps;
  for (int k = 0; k < 200; ++k) steps.push_back(1e-3 * ((k * 37) % 200 + 1));
  const StepTimeFigures figures = SummarizeStepTimes(steps);
  EXPECT_NEAR(figures.mean, 0.1005, 1e-15);
  EXPECT_DOUBLE_EQ(figures.median, 0.100);
  EXPECT_DOUBLE_EQ(figures.p99, 0.198);
  EXPECT_DOUBLE_EQ(figures.max, 0.200);
}

TEST(PerfReportTest, TheMeanFollowsATailThatTheMedianIgnores) {
  // 99 steps of 1 ms and one of 101 ms: median 1 ms, mean 2 ms (the target is a
  // mean because a few long steps move it and not the median).
  std::vector<double> steps(99, 1e-3);
  steps.push_back(101e-3);
  const StepTimeFigures figures = SummarizeStepTimes(steps);
  EXPECT_DOUBLE_EQ(figures.median, 1e-3);
  EXPECT_NEAR(figures.mean, 2e-3, 1e-15);
  EXPECT_DOUBLE_EQ(figures.p99, 1e-3);
  EXPECT_DOUBLE_EQ(figures.max, 101e-3);
}

TEST(PerfReportTest, NoStepsGiveZeros) {
  const StepTimeFigures figures = SummarizeStepTimes({});
  EXPECT_EQ(figures.mean, 0.0);
  EXPECT_EQ(figures.median, 0.0);
  EXPECT_EQ(figures.p99, 0.0);
  EXPECT_EQ(figures.max, 0.0);
}

TEST(PerfReportTest, AStreamRecordsEveryStepAndItsMeanLiesInItsRange) {
  PoseGraph graph;
  const Status read = ReadG2o(std::string(CSSLAM_DATA_DIR) + "/sphere2500.g2o",
                              G2oReadOptions(), &graph);
  ASSERT_TRUE(read.ok()) << read.message();
  std::vector<Step> steps = MakeSteps(graph, 10);
  steps.resize(30);
  Configuration configuration;
  ASSERT_TRUE(ParseConfiguration("temporal+s+lc", &configuration).ok());
  PerfStreamOptions options;
  options.separator_size = 100;
  options.simulation.fixed_server_time = true;
  options.simulation.server_time_s = 0.085;
  PerfStreamResult result;
  const Status status =
      RunPerfStream(graph.pose_type(), steps, configuration, options, &result);
  ASSERT_TRUE(status.ok()) << status.message();
  ASSERT_EQ(result.device_solve_s.size(), steps.size());
  EXPECT_EQ(result.window.size(), steps.size());
  const StepTimeFigures figures = SummarizeStepTimes(result.device_solve_s);
  EXPECT_GT(figures.mean, 0.0);
  EXPECT_LE(figures.median, figures.p99);
  EXPECT_LE(figures.p99, figures.max);
  EXPECT_LE(figures.mean, figures.max);
  double sum = 0.0;
  for (const double s : result.device_solve_s) sum += s;
  EXPECT_NEAR(figures.mean, sum / static_cast<double>(steps.size()), 1e-15);
}

}  // namespace
}  // namespace csslam
