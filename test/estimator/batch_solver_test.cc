// The batch solver against optima found independently (Ceres' example error terms and
// GTSAM agreeing to 6 digits), in docs/concepts.md's cost convention ½Σ‖U e‖², UᵀU = Ω.

#include <string>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/batch_solver.h"

namespace csslam {
namespace {

struct Reference {
  const char* file;
  double optimum;
};

class BatchSolverReferenceTest : public ::testing::TestWithParam<Reference> {};

TEST_P(BatchSolverReferenceTest, ReachesTheIndependentOptimum) {
  const Reference ref = GetParam();
  PoseGraph graph;
  const Status read =
      ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + ref.file, G2oReadOptions(), &graph);
  ASSERT_TRUE(read.ok()) << read.message();
  const BatchSolverSummary summary = SolvePoseGraph(graph, BatchSolverOptions(), nullptr);
  ASSERT_TRUE(summary.usable) << summary.termination;
  EXPECT_NEAR(summary.final_cost, ref.optimum, 1e-4 * ref.optimum) << summary.BriefReport();
  EXPECT_LT(summary.final_cost, summary.initial_cost);
}

INSTANTIATE_TEST_SUITE_P(
    BundledDatasets, BatchSolverReferenceTest,
    ::testing::Values(Reference{"manhattan.g2o", 1766.7294}, Reference{"intel.g2o", 22.208920},
                      Reference{"parking-garage.g2o", 0.63419359},
                      Reference{"smallGrid3D.g2o", 512.69914},
                      Reference{"sphere2500.g2o", 677.00865}),
    [](const auto& info) {
      std::string name = info.param.file;
      name = name.substr(0, name.find('.'));
      for (char& c : name) {
        if (c == '-') c = '_';
      }
      return name;
    });

// Adding the graph step by step and re-solving warm-started ends at the same optimum
// as one batch solve.
TEST(BatchSolverTest, IncrementalUseReachesTheBatchOptimum) {
  PoseGraph graph;
  ASSERT_TRUE(
      ReadG2o(std::string(CSSLAM_DATA_DIR) + "/intel.g2o", G2oReadOptions(), &graph).ok());
  PoseGraph batch;
  const BatchSolverSummary batch_summary =
      SolvePoseGraph(graph, BatchSolverOptions(), &batch);
  BatchSolver solver{BatchSolverOptions()};
  BatchSolverSummary last;
  for (const Step& step : MakeSteps(graph, 100)) {
    solver.AddStep(step, graph.pose_type());
    last = solver.Solve();
    ASSERT_TRUE(last.usable);
  }
  EXPECT_NEAR(last.final_cost, batch_summary.final_cost, 1e-6 * batch_summary.final_cost);
  double max_difference = 0.0;
  for (const auto& [key, vertex] : batch.vertices) {
    max_difference =
        std::max(max_difference, (solver.Value(key) - vertex.value).head<2>().norm());
  }
  EXPECT_LT(max_difference, 1e-4);
}

TEST(BatchSolverOptionsTest, RejectsInvalidOptions) {
  std::string error;
  BatchSolverOptions options;
  EXPECT_TRUE(options.IsValid(&error));
  options.max_iterations = -1;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("max_iterations"), std::string::npos);
  options = BatchSolverOptions();
  options.function_tolerance = -1.0;
  EXPECT_FALSE(options.IsValid(&error));
  options = BatchSolverOptions();
  options.initial_trust_region_radius = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("initial_trust_region_radius"), std::string::npos);
}

}  // namespace
}  // namespace csslam
