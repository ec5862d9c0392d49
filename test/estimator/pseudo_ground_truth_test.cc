#include <filesystem>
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

TEST(PseudoGroundTruthTest, RejectsBadOptions) {
  PseudoGroundTruthOptions options;
  options.poses_per_step = 0;
  PseudoGroundTruth pgt;
  EXPECT_FALSE(ComputePseudoGroundTruth(SmallGraph(), options, &pgt).ok());
  EXPECT_FALSE(ComputePseudoGroundTruth(PoseGraph(), PseudoGroundTruthOptions(), &pgt).ok());
}

}  // namespace
}  // namespace csslam
