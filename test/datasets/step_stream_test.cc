#include <set>

#include <gtest/gtest.h>

#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "estimator/initial_values.h"

namespace csslam {
namespace {

TEST(StepStreamTest, StepsCarryTheirPosesAndEveryEdgeOnceWhenItsEndpointsArrive) {
  ManhattanOptions options;
  options.poses = 95;
  const PoseGraph graph = GenerateManhattan(options);
  const std::vector<Step> steps = MakeSteps(graph, 10);
  ASSERT_EQ(steps.size(), 10u);
  EXPECT_EQ(steps.back().new_poses.size(), 5u);
  std::set<Key> arrived;
  size_t edges = 0;
  for (const Step& step : steps) {
    for (const Key key : step.new_poses) arrived.insert(key);
    for (const Edge& edge : step.edges) {
      EXPECT_TRUE(arrived.count(edge.from) && arrived.count(edge.to));
      // Arrives with the later endpoint: one of them is new in this step.
      const bool touches_new =
          std::count(step.new_poses.begin(), step.new_poses.end(), edge.from) ||
          std::count(step.new_poses.begin(), step.new_poses.end(), edge.to);
      EXPECT_TRUE(touches_new);
    }
    edges += step.edges.size();
  }
  EXPECT_EQ(edges, graph.edges.size());
  EXPECT_EQ(arrived.size(), graph.vertices.size());
}

// The graph after N poses is what the stream has delivered by then.
// --poses_per_step=2147483646 crashed the stream (the step count overflowed int).
TEST(StepStreamTest, APoseCountNearIntMaxPerStepIsOneStep) {
  ManhattanOptions options;
  options.poses = 25;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(options), 2147483646);
  ASSERT_EQ(steps.size(), 1u);
  EXPECT_EQ(steps[0].new_poses.size(), 25u);
}

// One clock for every trajectory file: each pose its own time, in stream order, a step's
// poses inside its period.
TEST(StepStreamTest, PoseTimesAreDistinctAndSpreadOverEachStepsPeriod) {
  ManhattanOptions options;
  options.poses = 25;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(options), 10);
  const std::map<Key, double> times = PoseTimes(steps, 0.02);
  ASSERT_EQ(times.size(), 25u);
  EXPECT_DOUBLE_EQ(times.at(steps[1].new_poses[0]), 0.02);
  EXPECT_DOUBLE_EQ(times.at(steps[1].new_poses[5]), 0.03);
  EXPECT_DOUBLE_EQ(times.at(steps[2].new_poses[4]), 0.04 + 0.8 * 0.02);  // 5 poses
  double last = -1.0;
  for (const Step& step : steps) {
    for (const Key key : step.new_poses) {
      EXPECT_GT(times.at(key), last);
      EXPECT_LT(times.at(key), (step.index + 1) * 0.02);
      last = times.at(key);
    }
  }
}

TEST(StepStreamTest, PrefixIsTheStreamAfterItsPoses) {
  ManhattanOptions options;
  options.poses = 95;
  PoseGraph graph = GenerateManhattan(options);
  graph.fixed = {0, 80};
  const PoseGraph prefix = graph.Prefix(50);
  ASSERT_EQ(prefix.NumPoses(), 50);
  EXPECT_EQ(prefix.vertices.rbegin()->first, 49);
  EXPECT_EQ(prefix.fixed, std::set<Key>{0});
  size_t edges = 0;
  for (const Step& step : MakeSteps(graph, 10)) {
    if (step.index < 5) edges += step.edges.size();
  }
  EXPECT_EQ(prefix.edges.size(), edges);
  for (const Edge& edge : prefix.edges) {
    EXPECT_TRUE(prefix.vertices.count(edge.from) && prefix.vertices.count(edge.to));
  }
  EXPECT_EQ(graph.Prefix(1000).NumPoses(), 95);
}

TEST(StepStreamTest, NonContiguousIdsAreCutInIdOrder) {
  PoseGraph graph;
  for (const Key key : {7, 3, 100, 42}) {
    graph.vertices[key] = Vertex{VariableType::kPose2, IdentityPose(VariableType::kPose2)};
  }
  const std::vector<Step> steps = MakeSteps(graph, 3);
  ASSERT_EQ(steps.size(), 2u);
  EXPECT_EQ(steps[0].new_poses, (std::vector<Key>{3, 7, 42}));
  EXPECT_EQ(steps[1].new_poses, (std::vector<Key>{100}));
}

TEST(InitialValuesTest, ComposesOdometryFromTheCurrentEstimates) {
  const VariableType type = VariableType::kPose2;
  Step step;
  step.new_poses = {1, 2};
  step.file_values = {IdentityPose(type), IdentityPose(type)};
  Edge odometry{0, 0, 1, type, EdgeKind::kRelativePose,
            Eigen::Vector3d(1.0, 0.0, M_PI / 2), Eigen::Matrix3d::Identity(), {}, {}};
  Edge second{1, 1, 2, type, EdgeKind::kRelativePose,
            Eigen::Vector3d(2.0, 0.0, 0.0), Eigen::Matrix3d::Identity(), {}, {}};
  // A loop closure from 2 back to 0 that disagrees: odometry must win for pose 1.
  Edge loop{2, 0, 2, type, EdgeKind::kRelativePose,
            Eigen::Vector3d(50.0, 0.0, 0.0), Eigen::Matrix3d::Identity(), {}, {}};
  step.edges = {loop, second, odometry};
  const Eigen::VectorXd origin = Eigen::Vector3d(10.0, 0.0, 0.0);
  const auto guesses = InitialGuesses(step, type, [&](Key key) {
    return key == 0 ? &origin : nullptr;
  });
  EXPECT_LT((guesses.at(1) - Eigen::Vector3d(11.0, 0.0, M_PI / 2)).norm(), 1e-12);
  EXPECT_LT((guesses.at(2) - Eigen::Vector3d(11.0, 2.0, M_PI / 2)).norm(), 1e-12);
}

}  // namespace
}  // namespace csslam
