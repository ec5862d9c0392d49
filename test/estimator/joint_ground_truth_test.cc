#include "estimator/joint_ground_truth.h"

#include <gtest/gtest.h>

#include "datasets/multi_device.h"
#include "datasets/pose_ops.h"
#include "datasets/synthetic.h"
#include "estimator/batch_solver.h"

namespace csslam {
namespace {

PoseGraph Graph() {
  ManhattanOptions options;
  options.poses = 240;
  options.seed = 5;
  options.grid_size = 6;
  return GenerateManhattan(options);
}

// One device: the joint reference is the single-device pseudo ground truth.
TEST(JointGroundTruthTest, OneDeviceIsThePseudoGroundTruth) {
  const PoseGraph graph = Graph();
  MultiDeviceGraph split;
  ASSERT_TRUE(SplitGraph(graph, 1, &split).ok());
  PseudoGroundTruthOptions options;
  options.poses_per_step = 10;
  std::vector<PseudoGroundTruth> joint;
  ASSERT_TRUE(ComputeJointGroundTruth(split, options, &joint).ok());
  PseudoGroundTruth single;
  ASSERT_TRUE(ComputePseudoGroundTruth(split.devices[0], options, &single).ok());
  ASSERT_EQ(joint.size(), 1u);
  ASSERT_EQ(joint[0].new_pose_values.size(), single.new_pose_values.size());
  for (size_t k = 0; k < single.new_pose_values.size(); ++k) {
    for (const auto& [key, value] : single.new_pose_values[k]) {
      EXPECT_LT((joint[0].new_pose_values[k].at(key) - value).norm(), 1e-6) << k << " " << key;
    }
  }
}

// After the last step every edge has arrived: each device's part of the reference is the
// batch optimum of the whole graph, seen from that device's first pose.
TEST(JointGroundTruthTest, TheLastStepIsTheWholeGraphsOptimumInEachDevicesFrame) {
  const PoseGraph graph = Graph();
  PoseGraph solved;
  ASSERT_TRUE(SolvePoseGraph(graph, BatchSolverOptions(), &solved).usable);
  for (const int devices : {2, 3}) {
    SCOPED_TRACE(devices);
    MultiDeviceGraph split;
    ASSERT_TRUE(SplitGraph(graph, devices, &split).ok());
    PseudoGroundTruthOptions options;
    options.poses_per_step = 10;
    std::vector<PseudoGroundTruth> joint;
    ASSERT_TRUE(ComputeJointGroundTruth(split, options, &joint).ok());
    const std::vector<Key> order = graph.OrderedKeys();
    size_t rank = 0;
    for (int d = 0; d < devices; ++d) {
      const Eigen::VectorXd first = solved.vertices.at(order[rank]).value;
      for (const Key key : split.devices[d].OrderedKeys()) {
        const Eigen::VectorXd expected =
            BetweenPoses(VariableType::kPose2, first, solved.vertices.at(order[rank++]).value);
        const Eigen::VectorXd& got = joint[d].final_values.at(key);
        EXPECT_LT((Translation(VariableType::kPose2, got) -
                   Translation(VariableType::kPose2, expected)).norm(), 1e-5);
        EXPECT_LT(RotationAngleBetween(VariableType::kPose2, got, expected), 1e-6);
      }
    }
  }
}

}  // namespace
}  // namespace csslam
