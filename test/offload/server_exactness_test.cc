// The server's incremental cycles reach the batch optimum: a whole bundled stream fed
// to a temporal server (W = 300) in cycles of a few steps, each cycle warm-started from
// the last on the kept system (KeptSystemSolver), ends at the cost Ceres' batch solve
// of the whole graph reaches from the file's values, to 1e-6 relative (the issue's
// check on M3500, intel, sphere2500, parking-garage). Costs only, no timings.

#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/batch_solver.h"
#include "offload/server.h"

namespace csslam {
namespace {

struct Case {
  const char* file;
  int steps_per_cycle;
};

class ServerExactnessTest : public ::testing::TestWithParam<Case> {};

TEST_P(ServerExactnessTest, EndOfStreamCostIsTheBatchOptimum) {
  PoseGraph graph;
  const Status read = ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + GetParam().file,
                              G2oReadOptions(), &graph);
  ASSERT_TRUE(read.ok()) << read.message();
  const std::vector<Step> steps = MakeSteps(graph, 10);
  const BatchSolverSummary batch = SolvePoseGraph(graph, BatchSolverOptions(), nullptr);
  ASSERT_TRUE(batch.usable) << batch.termination;

  ServerOptions options;
  options.separator_size = 300;
  Server server(graph.pose_type(), options);
  const int every = GetParam().steps_per_cycle;
  ServerCycleSummary cycle;
  for (size_t k = 0; k < steps.size(); ++k) {
    StepMessage message;
    message.step = steps[k].index;
    message.new_poses = steps[k].new_poses;
    message.edges = steps[k].edges;
    message.file_values = steps[k].file_values;
    server.Receive(message);
    if ((k + 1) % every != 0 && k + 1 != steps.size()) continue;
    // Summaries only at every 10th cycle (the marginal is not what is checked here).
    const bool summarize = ((k + 1) / every) % 10 == 0;
    server.RunCycle(&cycle, true, summarize);
    ASSERT_TRUE(cycle.error.empty()) << cycle.error;
    EXPECT_LT(cycle.iterations, options.max_iterations) << "cycle at step " << k;
  }
  EXPECT_EQ(server.problem().NumVariables(), static_cast<int>(graph.vertices.size()));
  EXPECT_EQ(server.problem().NumFactors(), static_cast<int>(graph.edges.size()));
  EXPECT_NEAR(cycle.final_cost, server.problem().Cost(), 1e-9 * cycle.final_cost);
  EXPECT_NEAR(cycle.final_cost, batch.final_cost, 1e-6 * batch.final_cost)
      << "server " << cycle.final_cost << ", batch " << batch.final_cost;
}

INSTANTIATE_TEST_SUITE_P(Datasets, ServerExactnessTest,
                         ::testing::Values(Case{"manhattan.g2o", 2}, Case{"intel.g2o", 2},
                                           Case{"sphere2500.g2o", 10},
                                           Case{"parking-garage.g2o", 10}),
                         [](const auto& info) {
                           std::string name = info.param.file;
                           return name.substr(0, name.find_first_of(".-"));
                         });

}  // namespace
}  // namespace csslam
