#include "estimator/joint_ground_truth.h"

#include <gtest/gtest.h>

#include "datasets/multi_device.h"
#include "datasets/pose_ops.h"
#include "datasets/synthetic.h"
#include "datasets/vio_generator.h"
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

// Two walkers of the VIO generator on a small floor, each device's landmarks its own,
// tied by place edges: after the last step each device's part of the reference, its
// landmarks included, is the batch optimum of the whole merged graph in its frame.
TEST(JointGroundTruthTest, WalkersWithLandmarksReachTheMergedGraphsOptimum) {
  VioOptions o;
  o.floor_size_x = o.floor_size_y = 24.0;
  o.rooms_x = o.rooms_y = 2;
  o.num_keyframes = 500;
  o.max_observations_per_keyframe = 12;
  VioWalkersOptions w;
  w.place_radius = 2.0;
  w.place_max_angle_rad = 1.5;
  w.place_min_spacing = 10;
  MultiDeviceGraph split;
  std::vector<Eigen::VectorXd> starts;
  ASSERT_TRUE(GenerateVioWalkers(o, w, &split, nullptr, &starts).ok());
  ASSERT_GE(split.inter_device.size(), 2u) << "the walkers must meet for this test";
  ASSERT_GT(split.devices[1].NumLandmarks(), 100);
  const auto merged_key = [](int device, Key key) { return 1000000 * device + key; };
  PoseGraph merged;  // values on the floor (the truth's starts), device 0's pose 0 first
  for (int d = 0; d < 2; ++d) {
    for (const auto& [key, vertex] : split.devices[d].vertices) {
      merged.vertices[merged_key(d, key)] =
          Vertex{vertex.type, MoveRigidly(VariableType::kPose3, vertex.type, starts[d], vertex.value)};
    }
    for (Edge edge : split.devices[d].edges) {
      edge.from = merged_key(d, edge.from);
      edge.to = merged_key(d, edge.to);
      merged.edges.push_back(edge);
    }
  }
  for (const InterDeviceEdge& inter : split.inter_device) {
    Edge edge = inter.edge;
    edge.from = merged_key(inter.from.device, inter.from.key);
    edge.to = merged_key(inter.to.device, inter.to.key);
    merged.edges.push_back(edge);
  }
  PoseGraph solved;
  ASSERT_TRUE(SolvePoseGraph(merged, BatchSolverOptions(), &solved).usable);

  PseudoGroundTruthOptions options;
  options.poses_per_step = 50;
  std::vector<PseudoGroundTruth> joint;
  const Status status = ComputeJointGroundTruth(split, options, &joint);
  ASSERT_TRUE(status.ok()) << status.message();
  for (int d = 0; d < 2; ++d) {
    const Eigen::VectorXd to_device =
        InversePose(VariableType::kPose3, solved.vertices.at(merged_key(d, 0)).value);
    for (const auto& [key, vertex] : split.devices[d].vertices) {
      const Eigen::VectorXd expected = MoveRigidly(VariableType::kPose3, vertex.type, to_device,
                                                   solved.vertices.at(merged_key(d, key)).value);
      const Eigen::VectorXd& got = joint[d].final_values.at(key);
      EXPECT_LT((Translation(vertex.type, got) - Translation(vertex.type, expected)).norm(), 1e-4)
          << d << ":" << key;
      if (IsPose(vertex.type)) {
        EXPECT_LT(RotationAngleBetween(VariableType::kPose3, got, expected), 1e-5);
      }
    }
  }
}

}  // namespace
}  // namespace csslam
