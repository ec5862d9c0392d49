#include "offload/map_server.h"

#include <gtest/gtest.h>

#include "datasets/multi_device.h"
#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "datasets/synthetic.h"

namespace csslam {
namespace {

StepMessage MessageOf(const Step& step) {
  StepMessage message;
  message.step = step.index;
  message.new_poses = step.new_poses;
  message.edges = step.edges;
  message.file_values = step.file_values;
  message.held = step.new_poses;
  return message;
}

ServerOptions TightOptions() {
  ServerOptions options;
  options.separator_size = 15;
  options.max_iterations = 100;
  options.function_tolerance = 1e-15;
  return options;
}

TEST(MapServerTest, RefusesBadDevicesKeysAndOptions) {
  MapServer server(VariableType::kPose2, 2, TightOptions());
  StepMessage step;
  step.new_poses = {0};
  step.file_values = {IdentityPose(VariableType::kPose2)};
  EXPECT_FALSE(server.Receive(-1, step).ok());
  EXPECT_FALSE(server.Receive(2, step).ok());
  StepMessage far = step;
  far.new_poses = {Key{1} << 40};
  const Status status = server.Receive(0, far);
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("outside [0, 2^40)"), std::string::npos);
  EXPECT_FALSE(server.HasPendingSteps());
  InterDeviceEdge edge;
  edge.from = {0, 1};
  edge.to = {5, 1};
  edge.edge.type = VariableType::kPose2;
  EXPECT_FALSE(server.AddInterDeviceEdge(edge).ok());
  edge.to = {1, 1};
  edge.edge.type = VariableType::kPose3;
  EXPECT_FALSE(server.AddInterDeviceEdge(edge).ok());
  ServerOptions bad = TightOptions();
  bad.separator_size = 0;
  std::string error;
  EXPECT_FALSE(MapServer::IsValidOptions(bad, &error));
  EXPECT_NE(error.find("separator_size"), std::string::npos);
}

// Devices that nothing ties share nothing: each one's summaries are those a server of
// its own would send (the same separators, values and marginal, to solver tolerance),
// although both devices use the same ids; spatial separators with the same chain.
TEST(MapServerTest, UntiedDevicesGetTheSummariesOfTheirOwnSessions) {
  for (const SeparatorPolicy policy : {SeparatorPolicy::kTemporal, SeparatorPolicy::kSpatial}) {
    SCOPED_TRACE(policy == SeparatorPolicy::kSpatial ? "spatial" : "temporal");
    ServerOptions options = TightOptions();
    options.policy = policy;
    std::vector<std::vector<Step>> streams;
    for (const int seed : {3, 4}) {
      ManhattanOptions world;
      world.poses = 120;
      world.seed = seed;
      world.grid_size = 5;
      streams.push_back(MakeSteps(GenerateManhattan(world), 5));
    }
    MapServer map(VariableType::kPose2, 2, options);
    std::vector<std::unique_ptr<Server>> alone;
    for (int d = 0; d < 2; ++d) {
      alone.push_back(std::make_unique<Server>(VariableType::kPose2, options));
    }
    for (size_t k = 0; k < streams[0].size(); ++k) {
      for (int d = 0; d < 2; ++d) {
        ASSERT_TRUE(map.Receive(d, MessageOf(streams[d][k])).ok());
        alone[d]->Receive(MessageOf(streams[d][k]));
      }
      MapCycleSummary cycle;
      const auto summaries = map.RunCycle(&cycle);
      ASSERT_TRUE(cycle.error.empty()) << cycle.error;
      ASSERT_EQ(summaries.size(), 2u);
      EXPECT_FALSE(map.Tied(0, 1));
      for (const auto& [d, summary] : summaries) {
        SCOPED_TRACE(testing::Message() << "step " << k << " device " << d);
        const std::optional<SummaryMessage> own = alone[d]->RunCycle();
        ASSERT_TRUE(own.has_value());
        EXPECT_EQ(summary.server_step, own->server_step);
        EXPECT_EQ(summary.separators, own->separators);
        ASSERT_EQ(summary.separator_values.size(), own->separator_values.size());
        for (size_t i = 0; i < own->separator_values.size(); ++i) {
          EXPECT_LT((summary.separator_values[i] - own->separator_values[i]).norm(), 1e-6);
        }
        EXPECT_EQ(summary.marginal.keys, own->marginal.keys);
        if (own->marginal.keys.empty()) continue;
        const double scale = own->marginal.information.norm();
        EXPECT_LT((summary.marginal.information - own->marginal.information).norm(),
                  1e-6 * scale);
        EXPECT_LT((summary.marginal.gradient - own->marginal.gradient).norm(), 1e-6 * scale);
      }
    }
  }
}

// The first inter-device edge ties the frames: device 1's part moves rigidly (its own
// estimate, relative to its first pose, is unchanged by the move) and the edge holds.
TEST(MapServerTest, TheFirstInterDeviceEdgeTiesTheFrames) {
  ManhattanOptions options;
  options.poses = 60;
  options.seed = 2;
  MultiDeviceGraph split;
  ASSERT_TRUE(SplitGraph(GenerateManhattan(options), 2, &split).ok());
  MapServer map(VariableType::kPose2, 2, TightOptions());
  std::vector<std::vector<Step>> steps;
  for (int d = 0; d < 2; ++d) steps.push_back(MakeSteps(split.devices[d], 30));
  // The two segments' joining odometry edge (device 0's last pose, device 1's first).
  const InterDeviceEdge* joint = nullptr;
  for (const InterDeviceEdge& edge : split.inter_device) {
    if (edge.from.device == 0 && edge.from.key == 29 && edge.to.device == 1 &&
        edge.to.key == 0) {
      joint = &edge;
    }
  }
  ASSERT_NE(joint, nullptr);
  ASSERT_TRUE(map.AddInterDeviceEdge(*joint).ok());
  for (int d = 0; d < 2; ++d) ASSERT_TRUE(map.Receive(d, MessageOf(steps[d][0])).ok());
  MapCycleSummary cycle;
  const auto summaries = map.RunCycle(&cycle);
  EXPECT_EQ(cycle.ties, 1);
  // Device 1 hangs from device 0's separators by that one edge: it adds no information
  // to device 0's summary (exactly none, not the Schur complement's rounding noise of
  // either sign, which the device refused), which is then its own session's.
  EXPECT_TRUE(cycle.error.empty()) << cycle.error;
  ASSERT_EQ(summaries.size(), 2u);
  Server alone(VariableType::kPose2, TightOptions());
  alone.Receive(MessageOf(steps[0][0]));
  const std::optional<SummaryMessage> own = alone.RunCycle();
  ASSERT_TRUE(own.has_value());
  const SummaryMessage& shared = summaries[0].second;
  EXPECT_EQ(shared.marginal.keys, own->marginal.keys);
  ASSERT_EQ(shared.marginal.information.rows(), own->marginal.information.rows());
  EXPECT_LT((shared.marginal.information - own->marginal.information).norm(),
            1e-6 * own->marginal.information.norm());
  EXPECT_EQ(cycle.inter_device_edges, 1);
  EXPECT_TRUE(map.Tied(0, 1));
  // One edge ties, nothing pulls against it: the edge holds at the optimum.
  const Eigen::VectorXd a = map.problem().Value(MapServer::MapKey(0, 29));
  const Eigen::VectorXd b = map.problem().Value(MapServer::MapKey(1, 0));
  EXPECT_LT((BetweenPoses(VariableType::kPose2, a, b) - joint->edge.measurement).norm(), 1e-6);
  const auto estimate = map.DeviceEstimate(1);
  EXPECT_LT((estimate.at(0) - IdentityPose(VariableType::kPose2)).norm(), 1e-12);
  EXPECT_FALSE(map.problem().IsConstant(MapServer::MapKey(1, 0)));
  EXPECT_TRUE(map.problem().IsConstant(MapServer::MapKey(0, 0)));
}

// +lc across devices: a step of device 1 whose new pose an inter-device edge ties to
// device 0's history gets a package with that pose under ForeignKey, its value in
// device 1's frame and its prior.
TEST(MapServerTest, ALoopClosurePackageBringsAnotherDevicesPose) {
  ManhattanOptions generated;
  generated.poses = 60;
  generated.seed = 2;
  MultiDeviceGraph split;
  ASSERT_TRUE(SplitGraph(GenerateManhattan(generated), 2, &split).ok());
  ServerOptions options = TightOptions();
  options.early_loop_closure = true;
  MapServer map(VariableType::kPose2, 2, options);
  for (const InterDeviceEdge& edge : split.inter_device) {
    if (edge.from == (DeviceKey{0, 29}) && edge.to == (DeviceKey{1, 0})) {
      ASSERT_TRUE(map.AddInterDeviceEdge(edge).ok());  // ties the frames in the first cycle
    }
  }
  InterDeviceEdge closure;
  closure.from = {1, 15};
  closure.to = {0, 5};
  closure.edge.type = VariableType::kPose2;
  closure.edge.measurement = Eigen::Vector3d(0.5, 0.0, 0.1);
  closure.edge.information = Eigen::Matrix3d::Identity();
  ASSERT_TRUE(map.AddInterDeviceEdge(closure).ok());
  std::vector<std::vector<Step>> steps;
  for (int d = 0; d < 2; ++d) steps.push_back(MakeSteps(split.devices[d], 10));
  for (const Step& step : steps[0]) ASSERT_TRUE(map.Receive(0, MessageOf(step)).ok());
  ASSERT_TRUE(map.Receive(1, MessageOf(steps[1][0])).ok());
  MapCycleSummary cycle;
  map.RunCycle(&cycle);  // publishes
  ASSERT_TRUE(map.Tied(0, 1));
  StepMessage next = MessageOf(steps[1][1]);
  for (Key k = 0; k < 10; ++k) next.held.push_back(k);
  const std::optional<LoopClosurePackage> package = map.LoopClosurePackageFor(1, next);
  ASSERT_TRUE(package.has_value());
  EXPECT_EQ(package->step, 1);
  const Key foreign = MapServer::ForeignKey(0, 5);
  EXPECT_GE(foreign, Key{1} << 40);
  ASSERT_EQ(package->edges.size(), 1u);
  EXPECT_EQ(package->edges[0].from, 15);
  EXPECT_EQ(package->edges[0].to, foreign);
  ASSERT_EQ(package->variables, std::vector<Key>{foreign});
  const Eigen::VectorXd expected = BetweenPoses(
      VariableType::kPose2, map.problem().Value(MapServer::MapKey(1, 0)),
      map.problem().Value(MapServer::MapKey(0, 5)));
  EXPECT_LT((package->values[0] - expected).norm(), 1e-12);
  ASSERT_EQ(package->prior.keys, std::vector<Key>{foreign});
  EXPECT_GT(package->prior.information.trace(), 0.0);
  // Once a cycle has integrated the step, its summary covers the package.
  ASSERT_TRUE(map.Receive(1, next).ok());
  map.RunCycle(&cycle);
  EXPECT_FALSE(map.LoopClosurePackageFor(1, next).has_value());
  EXPECT_EQ(map.covered_packages_skipped(), 1);
}

}  // namespace
}  // namespace csslam
