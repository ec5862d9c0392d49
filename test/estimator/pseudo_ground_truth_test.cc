#include <filesystem>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/synthetic.h"
#include "estimator/batch_solver.h"
#include "estimator/pseudo_ground_truth.h"

namespace csslam {
namespace {

PoseGraph SmallGraph() {
  ManhattanOptions options;
  options.poses = 200;
  options.seed = 3;
  return GenerateManhattan(options);
}

// The last step's pseudo ground truth is the batch optimum of the whole graph, and
// each step's values are the optimum of the graph cut at that step.
TEST(PseudoGroundTruthTest, EachStepIsTheBatchOptimumOfItsPrefix) {
  const PoseGraph graph = SmallGraph();
  PseudoGroundTruthOptions options;
  options.poses_per_step = 10;
  PseudoGroundTruth pgt;
  ASSERT_TRUE(ComputePseudoGroundTruth(graph, options, &pgt).ok());
  ASSERT_EQ(pgt.new_pose_values.size(), 20u);
  EXPECT_FALSE(pgt.from_cache);

  // The references are cold solves from odometry with Ceres' default trust region,
  // not the pseudo ground truth's warm-started near-Gauss-Newton ones.
  PoseGraph solved;
  ASSERT_TRUE(SolvePoseGraph(graph, BatchSolverOptions(), &solved).usable);
  for (const auto& [key, vertex] : solved.vertices) {
    EXPECT_LT((pgt.final_values.at(key) - vertex.value).norm(), 1e-5) << key;
  }
  // Step 9: the prefix of the first 100 poses and the edges among them.
  PoseGraph prefix;
  for (const auto& [key, vertex] : graph.vertices) {
    if (prefix.vertices.size() < 100) prefix.vertices[key] = vertex;
  }
  for (const Edge& edge : graph.edges) {
    if (prefix.vertices.count(edge.from) && prefix.vertices.count(edge.to)) {
      prefix.edges.push_back(edge);
    }
  }
  PoseGraph prefix_solved;
  ASSERT_TRUE(SolvePoseGraph(prefix, BatchSolverOptions(), &prefix_solved).usable);
  for (const auto& [key, value] : pgt.new_pose_values[9]) {
    EXPECT_LT((value - prefix_solved.vertices.at(key).value).norm(), 1e-5) << key;
  }
}

TEST(PseudoGroundTruthTest, CacheIsReusedAndKeyedByContent) {
  const std::string dir =
      (std::filesystem::temp_directory_path() / "csslam_pgt_cache_test").string();
  std::filesystem::remove_all(dir);
  PoseGraph graph = SmallGraph();
  PseudoGroundTruthOptions options;
  options.cache_dir = dir;
  PseudoGroundTruth first, second;
  ASSERT_TRUE(ComputePseudoGroundTruth(graph, options, &first).ok());
  EXPECT_FALSE(first.from_cache);
  ASSERT_TRUE(ComputePseudoGroundTruth(graph, options, &second).ok());
  EXPECT_TRUE(second.from_cache);
  ASSERT_EQ(first.new_pose_values.size(), second.new_pose_values.size());
  for (size_t k = 0; k < first.new_pose_values.size(); ++k) {
    for (const auto& [key, value] : first.new_pose_values[k]) {
      EXPECT_EQ(value, second.new_pose_values[k].at(key));
    }
  }
  const std::string key = PseudoGroundTruthCacheKey(graph, options);
  graph.edges[5].measurement[0] += 1e-3;
  EXPECT_NE(PseudoGroundTruthCacheKey(graph, options), key);
  PseudoGroundTruth changed;
  ASSERT_TRUE(ComputePseudoGroundTruth(graph, options, &changed).ok());
  EXPECT_FALSE(changed.from_cache);
  options.poses_per_step = 5;
  EXPECT_NE(PseudoGroundTruthCacheKey(graph, options), key);
  std::filesystem::remove_all(dir);
}

// Issue 25 item 5: the pseudo ground truth runs on the server's kept-system solver;
// at sampled steps of the bundled graphs (flat parking-garage, SE(3) sphere, SE(2)
// M3500 and intel) the state it holds is Ceres' batch optimum of the graph cut there,
// solved cold from the file's values: the same cost to 1e-8 relative (1e-12 absolute
// where the cut has no loop yet and both are 0). (Costs, not
// poses: garage's optimum has directions the cost barely sees, along which the two
// solves' poses differ by metres at the same cost to 12 digits.) The state at step k
// is the final values of the graph cut at step k, whose steps are the whole run's to
// the bit (each step's solve sees only what arrived by then).
struct DatasetCase {
  const char* file;
  int poses;
};

double CostAt(const PoseGraph& graph, const std::map<Key, Eigen::VectorXd>& values) {
  PoseGraph at = graph;
  for (auto& [key, vertex] : at.vertices) vertex.value = values.at(key);
  BatchSolverOptions evaluate_only;
  evaluate_only.max_iterations = 0;
  return SolvePoseGraph(at, evaluate_only, nullptr).initial_cost;
}

class PseudoGroundTruthDatasetTest : public ::testing::TestWithParam<DatasetCase> {};

TEST_P(PseudoGroundTruthDatasetTest, SampledStepsAreCeresBatchOptimaOfTheirPrefixes) {
  PoseGraph full;
  ASSERT_TRUE(ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + GetParam().file,
                      G2oReadOptions(), &full)
                  .ok());
  const PoseGraph graph = full.Prefix(GetParam().poses);
  PseudoGroundTruth pgt;
  ASSERT_TRUE(ComputePseudoGroundTruth(graph, PseudoGroundTruthOptions(), &pgt).ok());
  const int steps = static_cast<int>(pgt.new_pose_values.size());
  ASSERT_EQ(steps, GetParam().poses / 10);
  for (const int k : {steps / 3, 2 * steps / 3, steps - 1}) {
    const PoseGraph prefix = graph.Prefix(10 * (k + 1));
    PseudoGroundTruth cut;
    ASSERT_TRUE(ComputePseudoGroundTruth(prefix, PseudoGroundTruthOptions(), &cut).ok());
    ASSERT_EQ(cut.new_pose_values.size(), static_cast<size_t>(k + 1));
    EXPECT_EQ(cut.new_pose_values[k], pgt.new_pose_values[k]) << "step " << k;
    PoseGraph solved;
    const BatchSolverSummary reference = SolvePoseGraph(prefix, BatchSolverOptions(), &solved);
    ASSERT_TRUE(reference.usable) << reference.termination;
    EXPECT_NEAR(CostAt(prefix, cut.final_values), reference.final_cost,
                1e-8 * reference.final_cost + 1e-12)
        << GetParam().file << " step " << k;
  }
}

INSTANTIATE_TEST_SUITE_P(Bundled, PseudoGroundTruthDatasetTest,
                         ::testing::Values(DatasetCase{"manhattan.g2o", 600},
                                           DatasetCase{"intel.g2o", 1200},
                                           DatasetCase{"parking-garage.g2o", 400},
                                           DatasetCase{"sphere2500.g2o", 400}),
                         [](const auto& info) {
                           std::string name = info.param.file;
                           return name.substr(0, name.find_first_of("-."));
                         });

TEST(PseudoGroundTruthTest, RejectsBadOptions) {
  PseudoGroundTruthOptions options;
  options.poses_per_step = 0;
  PseudoGroundTruth pgt;
  EXPECT_FALSE(ComputePseudoGroundTruth(SmallGraph(), options, &pgt).ok());
  EXPECT_FALSE(ComputePseudoGroundTruth(PoseGraph(), PseudoGroundTruthOptions(), &pgt).ok());
}

}  // namespace
}  // namespace csslam
