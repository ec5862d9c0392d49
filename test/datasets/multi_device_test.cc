#include "datasets/multi_device.h"

#include <fstream>
#include <map>
#include <utility>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_ops.h"
#include "datasets/synthetic.h"

namespace csslam {
namespace {

// The original id of every device pose: segments are consecutive in id order.
std::map<std::pair<int, Key>, Key> OriginalIds(const PoseGraph& graph,
                                               const MultiDeviceGraph& split) {
  std::map<std::pair<int, Key>, Key> original;
  const std::vector<Key> order = graph.OrderedKeys();
  size_t rank = 0;
  for (size_t d = 0; d < split.devices.size(); ++d) {
    for (const Key key : split.devices[d].OrderedKeys()) {
      original[{static_cast<int>(d), key}] = order.at(rank++);
    }
  }
  EXPECT_EQ(rank, order.size());
  return original;
}

void ExpectSamePose(VariableType type, const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  EXPECT_LT((Translation(type, a) - Translation(type, b)).norm(), 1e-9);
  EXPECT_LT(RotationAngleBetween(type, a, b), 1e-9);
}

void CheckSplit(const PoseGraph& graph, int num_devices) {
  MultiDeviceGraph split;
  const Status status = SplitGraph(graph, num_devices, &split);
  ASSERT_TRUE(status.ok()) << status.message();
  ASSERT_EQ(static_cast<int>(split.devices.size()), num_devices);
  const VariableType type = graph.pose_type();
  const auto original = OriginalIds(graph, split);
  int poses = 0;
  for (int d = 0; d < num_devices; ++d) {
    const PoseGraph& device = split.devices[d];
    poses += device.NumPoses();
    // Sizes as equal as possible; ids 0, 1, ...; the first pose is the identity.
    EXPECT_LE(std::abs(device.NumPoses() - graph.NumPoses() / num_devices), 1);
    EXPECT_EQ(device.OrderedKeys().front(), 0);
    EXPECT_EQ(device.OrderedKeys().back(), device.NumPoses() - 1);
    ExpectSamePose(type, device.vertices.at(0).value, IdentityPose(type));
    // Re-anchoring is rigid: every pair of the device's poses keeps its relative pose.
    for (const auto& [key, vertex] : device.vertices) {
      const Key a = original.at({d, 0});
      const Key b = original.at({d, key});
      ExpectSamePose(type, vertex.value,
                     BetweenPoses(type, graph.vertices.at(a).value, graph.vertices.at(b).value));
    }
  }
  EXPECT_EQ(poses, graph.NumPoses());
  // Every original edge appears exactly once, in a device file or between devices, with
  // its measurement and information unchanged.
  std::map<std::pair<Key, Key>, int> seen;
  size_t edges = split.inter_device.size();
  for (int d = 0; d < num_devices; ++d) {
    edges += split.devices[d].edges.size();
    for (const Edge& edge : split.devices[d].edges) {
      ++seen[{original.at({d, edge.from}), original.at({d, edge.to})}];
    }
  }
  for (const InterDeviceEdge& inter : split.inter_device) {
    EXPECT_NE(inter.from.device, inter.to.device);
    EXPECT_EQ(inter.edge.from, inter.from.key);
    EXPECT_EQ(inter.edge.to, inter.to.key);
    ++seen[{original.at({inter.from.device, inter.from.key}),
            original.at({inter.to.device, inter.to.key})}];
  }
  EXPECT_EQ(edges, graph.edges.size());
  std::map<std::pair<Key, Key>, int> expected;
  for (const Edge& edge : graph.edges) ++expected[{edge.from, edge.to}];
  EXPECT_EQ(seen, expected);
  if (num_devices > 1) {
    EXPECT_GE(split.inter_device.size(), 1u);  // at least the odometry
  }

  // The files round-trip: each device's g2o, and the inter-device edges' text.
  for (const PoseGraph& device : split.devices) {
    PoseGraph read;
    ASSERT_TRUE(ReadG2oFromString(G2oToString(device), "device", G2oReadOptions(), &read).ok());
    // (The reader renormalizes SE(3) quaternions: equal to rounding.)
    ASSERT_EQ(read.vertices.size(), device.vertices.size());
    for (const auto& [key, vertex] : device.vertices) {
      EXPECT_LT((read.vertices.at(key).value - vertex.value).norm(), 1e-12);
    }
    ASSERT_EQ(read.edges.size(), device.edges.size());
    for (size_t i = 0; i < read.edges.size(); ++i) {
      EXPECT_EQ(read.edges[i].from, device.edges[i].from);
      EXPECT_EQ(read.edges[i].to, device.edges[i].to);
      EXPECT_LT((read.edges[i].measurement - device.edges[i].measurement).norm(), 1e-12);
    }
  }
  std::vector<InterDeviceEdge> read;
  const Status parsed = ParseInterDeviceEdges(InterDeviceEdgesToString(split.inter_device),
                                              "inter", num_devices, type, &read);
  ASSERT_TRUE(parsed.ok()) << parsed.message();
  ASSERT_EQ(read.size(), split.inter_device.size());
  for (size_t i = 0; i < read.size(); ++i) {
    EXPECT_EQ(read[i].from, split.inter_device[i].from);
    EXPECT_EQ(read[i].to, split.inter_device[i].to);
    EXPECT_LT((read[i].edge.measurement - split.inter_device[i].edge.measurement).norm(), 1e-12);
    EXPECT_EQ(read[i].edge.information, split.inter_device[i].edge.information);
  }
}

TEST(MultiDeviceTest, SplitsAPoseGraph2dIntoRigidlyReanchoredSegments) {
  ManhattanOptions options;
  options.poses = 301;
  const PoseGraph graph = GenerateManhattan(options);
  for (const int devices : {1, 2, 3, 4}) {
    SCOPED_TRACE(devices);
    CheckSplit(graph, devices);
  }
}

TEST(MultiDeviceTest, SplitsAPoseGraph3dIntoRigidlyReanchoredSegments) {
  Grid3dOptions options;
  options.poses = 200;
  const PoseGraph graph = GenerateGrid3d(options);
  for (const int devices : {2, 4}) {
    SCOPED_TRACE(devices);
    CheckSplit(graph, devices);
  }
}

TEST(MultiDeviceTest, RefusesWhatCannotBeSplit) {
  ManhattanOptions options;
  options.poses = 3;
  const PoseGraph graph = GenerateManhattan(options);
  MultiDeviceGraph split;
  EXPECT_FALSE(SplitGraph(graph, 0, &split).ok());
  const Status too_many = SplitGraph(graph, 4, &split);
  EXPECT_FALSE(too_many.ok());
  EXPECT_NE(too_many.message().find("3 poses into 4 devices"), std::string::npos);
  EXPECT_TRUE(SplitGraph(graph, 3, &split).ok());
}

TEST(MultiDeviceTest, InterDeviceLinesWithBadIdsOrNumbersNameTheLine) {
  const std::string good = "EDGE_SE2 0:4 1:0 1 0 0 1 0 0 1 0 1\n";
  std::vector<InterDeviceEdge> edges;
  ASSERT_TRUE(ParseInterDeviceEdges("# comment\n\n" + good, "f", 2, VariableType::kPose2,
                                    &edges)
                  .ok());
  ASSERT_EQ(edges.size(), 1u);
  EXPECT_EQ(edges[0].from, (DeviceKey{0, 4}));
  EXPECT_EQ(edges[0].to, (DeviceKey{1, 0}));
  const std::pair<const char*, const char*> bad[] = {
      {"EDGE_SE2 4 1:0 1 0 0 1 0 0 1 0 1", "not device-qualified"},
      {"EDGE_SE2 0:4 2:0 1 0 0 1 0 0 1 0 1", "names device 2"},
      {"EDGE_SE2 0:4 0:4 1 0 0 1 0 0 1 0 1", "itself"},
      {"EDGE_SE2 0:4 1:x 1 0 0 1 0 0 1 0 1", "x"},
      {"EDGE_SE2 0:4 1:0 1 0 0 1 0 0 1 0", "fields"},
      {"EDGE_SE2 0:4 1:0 1 0 0 -1 0 0 1 0 1", "positive"},
      {"EDGE_SE2 0:4 1:0 nan 0 0 1 0 0 1 0 1", "nan"},
      {"VERTEX_SE2 0 0 0 0", "expected EDGE_SE2"},
      {"EDGE_SE3:QUAT 0:4 1:0 0 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1",
       "pose type"},
  };
  for (const auto& [line, why] : bad) {
    const Status status = ParseInterDeviceEdges(good + line + "\n", "f", 2,
                                                VariableType::kPose2, &edges);
    ASSERT_FALSE(status.ok()) << line;
    EXPECT_EQ(status.message().rfind("f:2: ", 0), 0u) << status.message();
    EXPECT_NE(status.message().find(why), std::string::npos) << status.message();
  }
}

// Split files whose devices hold landmarks (csslam_generate --kind=vio --devices=K) read
// back as written; an inter-device edge may only name poses.
TEST(MultiDeviceTest, SplitFilesWithLandmarksReadBackAndEdgesNamePosesOnly) {
  const std::string prefix = ::testing::TempDir() + "/multi_device_test_landmarks";
  const std::string device =
      "PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1\n"
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
      "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n"
      "VERTEX_TRACKXYZ 2 2 1 0\n"
      "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n"
      "EDGE_SE3_TRACKXYZ 0 2 0 2 1 0 1 0 0 1 0 1\n"
      "EDGE_SE3_TRACKXYZ 1 2 0 1 1 0 1 0 0 1 0 1\n";
  const std::string edge = " 0 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
  const auto write = [](const std::string& path, const std::string& text) {
    std::ofstream(path) << text;
  };
  write(prefix + ".device0.g2o", device);
  write(prefix + ".device1.g2o", device);
  write(prefix + ".inter_device.txt", "EDGE_SE3:QUAT 0:1 1:0" + edge);
  MultiDeviceGraph split;
  Status status = ReadSplitFiles(prefix, 2, G2oReadOptions(), &split);
  ASSERT_TRUE(status.ok()) << status.message();
  ASSERT_EQ(split.devices.size(), 2u);
  EXPECT_EQ(split.devices[1].NumPoses(), 2);
  EXPECT_EQ(split.devices[1].NumLandmarks(), 1);
  EXPECT_EQ(split.devices[1].edges.size(), 3u);
  ASSERT_EQ(split.inter_device.size(), 1u);
  EXPECT_EQ(split.inter_device[0].to, (DeviceKey{1, 0}));
  write(prefix + ".inter_device.txt", "EDGE_SE3:QUAT 0:1 1:2" + edge);
  status = ReadSplitFiles(prefix, 2, G2oReadOptions(), &split);
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("device 1 has no pose 2"), std::string::npos)
      << status.message();
}

}  // namespace
}  // namespace csslam
