#include "datasets/initial_guess.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <string>
#include <vector>

#include "datasets/pose_ops.h"

namespace csslam {
namespace {

void AddVertex(PoseGraph* graph, Key id, VariableType type) {
  Vertex vertex;
  vertex.type = type;
  // A value that initialization must overwrite.
  vertex.value = Eigen::VectorXd::Constant(AmbientSize(type), 42.0);
  graph->vertices[id] = vertex;
}

void AddEdge2(PoseGraph* graph, Key from, Key to, double dx, double dy,
              double dtheta) {
  Edge edge;
  edge.from = from;
  edge.to = to;
  edge.type = VariableType::kPose2;
  edge.measurement = Eigen::Vector3d(dx, dy, dtheta);
  edge.information = Eigen::MatrixXd::Identity(3, 3);
  graph->edges.push_back(edge);
}

PoseGraph Graph2(const std::vector<Key>& ids) {
  PoseGraph graph;
  for (const Key id : ids) AddVertex(&graph, id, VariableType::kPose2);
  return graph;
}

void ExpectPose(const Eigen::VectorXd& actual,
                const Eigen::VectorXd& expected) {
  ASSERT_EQ(actual.size(), expected.size());
  for (int i = 0; i < actual.size(); ++i) {
    EXPECT_NEAR(actual[i], expected[i], 1e-12) << "entry " << i;
  }
}

TEST(InitializeByCompositionTest, ChainsOdometryFromLowestIdAtIdentity) {
  PoseGraph graph = Graph2({0, 1, 2});
  AddEdge2(&graph, 0, 1, 1.0, 0.0, M_PI / 2);
  AddEdge2(&graph, 1, 2, 1.0, 0.0, 0.0);
  AddEdge2(&graph, 0, 2, 5.0, 5.0,
           1.0);  // an inconsistent loop closure, not used
  std::string method;
  const Status status = InitializeByComposition(&graph, &method);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(method, "odometry");
  ExpectPose(graph.vertices.at(0).value, Eigen::Vector3d(0.0, 0.0, 0.0));
  ExpectPose(graph.vertices.at(1).value, Eigen::Vector3d(1.0, 0.0, M_PI / 2));
  ExpectPose(graph.vertices.at(2).value, Eigen::Vector3d(1.0, 1.0, M_PI / 2));
}

TEST(InitializeByCompositionTest, OdometryWalksBackwardEdgesByTheirInverse) {
  PoseGraph graph = Graph2({0, 1});
  // Pose of 0 in the frame of pose 1 = (1, 0, pi/2): R(-pi/2) * (-1, 0) = (0,
  // 1).
  AddEdge2(&graph, 1, 0, 0.0, 1.0, -M_PI / 2);
  std::string method;
  ASSERT_TRUE(InitializeByComposition(&graph, &method).ok());
  EXPECT_EQ(method, "odometry");
  ExpectPose(graph.vertices.at(1).value, Eigen::Vector3d(1.0, 0.0, M_PI / 2));
}

TEST(InitializeByCompositionTest, NonContiguousIdsChainInSortedOrder) {
  PoseGraph graph = Graph2({5, 9, 12});
  AddEdge2(&graph, 9, 12, 0.0, 2.0, 0.0);
  AddEdge2(&graph, 5, 9, 3.0, 0.0, 0.0);
  std::string method;
  ASSERT_TRUE(InitializeByComposition(&graph, &method).ok());
  EXPECT_EQ(method, "odometry");
  ExpectPose(graph.vertices.at(5).value, Eigen::Vector3d(0.0, 0.0, 0.0));
  ExpectPose(graph.vertices.at(9).value, Eigen::Vector3d(3.0, 0.0, 0.0));
  ExpectPose(graph.vertices.at(12).value, Eigen::Vector3d(3.0, 2.0, 0.0));
}

TEST(InitializeByCompositionTest, FallsBackToSpanningTreeWhenChainIsBroken) {
  PoseGraph graph = Graph2({0, 1, 2});
  AddEdge2(&graph, 0, 2, 2.0, 0.0, M_PI / 2);
  AddEdge2(&graph, 2, 1, 0.0, 1.0, 0.0);  // no edge between 0 and 1
  std::string method;
  const Status status = InitializeByComposition(&graph, &method);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(method, "spanning_tree");
  ExpectPose(graph.vertices.at(0).value, Eigen::Vector3d(0.0, 0.0, 0.0));
  ExpectPose(graph.vertices.at(2).value, Eigen::Vector3d(2.0, 0.0, M_PI / 2));
  // (0, 1) in the frame of pose 2 (rotated by pi/2) is (-1, 0) in the world.
  ExpectPose(graph.vertices.at(1).value, Eigen::Vector3d(1.0, 0.0, M_PI / 2));
}

TEST(InitializeByCompositionTest, ComposesSe3Poses) {
  PoseGraph graph;
  for (Key id : {0, 1, 2}) AddVertex(&graph, id, VariableType::kPose3);
  const Eigen::Quaterniond rz(
      Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()));
  for (Key from : {0, 1}) {
    Edge edge;
    edge.from = from;
    edge.to = from + 1;
    edge.type = VariableType::kPose3;
    edge.measurement.resize(7);
    edge.measurement << 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0;
    if (from == 0) edge.measurement.tail<4>() = rz.coeffs();
    edge.information = Eigen::MatrixXd::Identity(6, 6);
    graph.edges.push_back(edge);
  }
  std::string method;
  ASSERT_TRUE(InitializeByComposition(&graph, &method).ok());
  EXPECT_EQ(method, "odometry");
  ExpectPose(graph.vertices.at(0).value, IdentityPose(VariableType::kPose3));
  Eigen::VectorXd expected(7);
  expected << 1.0, 1.0, 0.0, rz.x(), rz.y(), rz.z(), rz.w();
  ExpectPose(graph.vertices.at(2).value, expected);
}

TEST(InitializeByCompositionTest, UnreachableVertexIsAnErrorAndLeavesGraph) {
  PoseGraph graph = Graph2({0, 1, 2, 3});
  AddEdge2(&graph, 0, 1, 1.0, 0.0, 0.0);
  AddEdge2(&graph, 2, 3, 1.0, 0.0, 0.0);
  std::string method = "unchanged";
  const Status status = InitializeByComposition(&graph, &method);
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("vertex 2 is not connected to vertex 0"),
            std::string::npos)
      << status.message();
  EXPECT_EQ(method, "unchanged");
  EXPECT_EQ(graph.vertices.at(1).value[0], 42.0);
}

TEST(InitializeByCompositionTest, EdgeToUnknownVertexIsAnError) {
  PoseGraph graph = Graph2({0, 1});
  AddEdge2(&graph, 0, 1, 1.0, 0.0, 0.0);
  AddEdge2(&graph, 1, 7, 1.0, 0.0, 0.0);
  const Status status = InitializeByComposition(&graph, nullptr);
  ASSERT_FALSE(status.ok());
  EXPECT_NE(status.message().find("unknown vertex 7"), std::string::npos)
      << status.message();
}

TEST(InitializeByCompositionTest, EmptyGraphIsAnError) {
  PoseGraph graph;
  EXPECT_FALSE(InitializeByComposition(&graph, nullptr).ok());
}

TEST(UnreachableVerticesTest, ListsVerticesNotConnectedToLowestId) {
  PoseGraph graph = Graph2({3, 4, 8, 9, 10});
  AddEdge2(&graph, 4, 3, 1.0, 0.0, 0.0);
  AddEdge2(&graph, 9, 8, 1.0, 0.0, 0.0);
  EXPECT_EQ(UnreachableVertices(graph), (std::vector<Key>{8, 9, 10}));
  AddEdge2(&graph, 4, 9, 1.0, 0.0, 0.0);
  AddEdge2(&graph, 10, 3, 1.0, 0.0, 0.0);
  EXPECT_TRUE(UnreachableVertices(graph).empty());
}

TEST(UnreachableVerticesTest, EmptyAndSingleVertexGraphsAreConnected) {
  EXPECT_TRUE(UnreachableVertices(PoseGraph()).empty());
  EXPECT_TRUE(UnreachableVertices(Graph2({6})).empty());
}

}  // namespace
}  // namespace csslam
