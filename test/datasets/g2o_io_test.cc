#include "datasets/g2o_io.h"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

namespace csslam {
namespace {

const std::string kDataDir = CSSLAM_DATA_DIR;

// An SE(2) edge line with identity information.
std::string Edge2(const std::string& ids,
                  const std::string& measurement = "1 0 0") {
  return "EDGE_SE2 " + ids + " " + measurement + " 1 0 0 1 0 1\n";
}

const char kVertices2[] =
    "VERTEX_SE2 0 0 0 0\n"
    "VERTEX_SE2 1 1 0 0\n";

// An SE(3) edge line with identity information.
std::string Edge3(const std::string& ids, const std::string& measurement) {
  return "EDGE_SE3:QUAT " + ids + " " + measurement +
         " 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n";
}

Status Read(const std::string& text, PoseGraph* graph,
            G2oReadSummary* summary = nullptr,
            const G2oReadOptions& options = G2oReadOptions()) {
  return ReadG2oFromString(text, "bad.g2o", options, graph, summary);
}

// Checks that `status` is an error whose message names the place and the
// problem.
::testing::AssertionResult IsErrorAt(const Status& status,
                                     const std::string& where,
                                     const std::string& phrase) {
  if (status.ok()) return ::testing::AssertionFailure() << "status is ok";
  for (const std::string& part : {where, phrase}) {
    if (status.message().find(part) == std::string::npos) {
      return ::testing::AssertionFailure()
             << "message '" << status.message() << "' lacks '" << part << "'";
    }
  }
  return ::testing::AssertionSuccess();
}

void ExpectNear(const Eigen::VectorXd& actual, const Eigen::VectorXd& expected,
                double tolerance = 1e-12) {
  ASSERT_EQ(actual.size(), expected.size());
  for (int i = 0; i < actual.size(); ++i) {
    EXPECT_NEAR(actual[i], expected[i], tolerance) << "entry " << i;
  }
}

double SmallestEigenvalue(const Eigen::MatrixXd& m) {
  return Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd>(m).eigenvalues()[0];
}

// --- Malformed input
// -----------------------------------------------------------

TEST(G2oReadTest, WrongFieldCount) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + "EDGE_SE2 0 1 1 0 0 1 0 0 1\n", &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:3:", "EDGE_SE2 expects 11 fields, got 9"));
}

TEST(G2oReadTest, WrongVertexFieldCount) {
  PoseGraph graph;
  EXPECT_TRUE(
      IsErrorAt(Read("VERTEX_SE3:QUAT 0 0 0 0 0 0 1\n", &graph),
                "bad.g2o:1:", "VERTEX_SE3:QUAT expects 8 fields, got 7"));
}

TEST(G2oReadTest, NonNumber) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + Edge2("0 1", "1.0x 0 0"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "('1.0x') is not a number"));
}

TEST(G2oReadTest, NaN) {
  PoseGraph graph;
  const Status status =
      Read("VERTEX_SE2 0 0 nan 0\nVERTEX_SE2 1 1 0 0\n" + Edge2("0 1"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:1:", "NaN"));
}

TEST(G2oReadTest, Inf) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + Edge2("0 1", "1 -inf 0"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "is inf"));
}

TEST(G2oReadTest, OverflowingNumber) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + Edge2("0 1", "1e999 0 0"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "overflows a double"));
}

TEST(G2oReadTest, NonIntegerId) {
  PoseGraph graph;
  EXPECT_TRUE(IsErrorAt(Read("VERTEX_SE2 1.5 0 0 0\n", &graph),
                        "bad.g2o:1:", "id '1.5' is not an integer"));
}

TEST(G2oReadTest, IdThatDoesNotFitInt64) {
  PoseGraph graph;
  EXPECT_TRUE(IsErrorAt(Read("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0 0\n" +
                                 Edge2("0 99999999999999999999"),
                             &graph),
                        "bad.g2o:3:", "does not fit a 64-bit integer"));
}

TEST(G2oReadTest, IndefiniteInformationRefused) {
  PoseGraph graph;
  // [[1, 2, 0], [2, 1, 0], [0, 0, 1]] has eigenvalues -1, 1 and 3.
  const Status status = Read(
      std::string(kVertices2) + "EDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n", &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:3:", "edge 0->1 is not positive definite"));
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "--repair_information"));
}

TEST(G2oReadTest, SemiDefiniteInformationRefused) {
  PoseGraph graph;
  const Status status = Read(
      std::string(kVertices2) + "EDGE_SE2 0 1 1 0 0 1 0 0 1 0 0\n", &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "not positive definite"));
}

TEST(G2oReadTest, IndefiniteInformationRepairedWhenAsked) {
  G2oReadOptions options;
  options.repair_information = true;
  PoseGraph graph;
  G2oReadSummary summary;
  const Status status = Read(std::string(kVertices2) + Edge2("1 0", "-1 0 0") +
                                 "EDGE_SE2 0 1 1 0 0 1 2 0 1 0 1\n",
                             &graph, &summary, options);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(summary.repaired_informations, 1);
  ASSERT_EQ(graph.edges.size(), 2u);
  EXPECT_TRUE(
      graph.edges[0].information.isApprox(Eigen::MatrixXd::Identity(3, 3)));
  const Eigen::MatrixXd& repaired = graph.edges[1].information;
  EXPECT_TRUE(repaired.isApprox(repaired.transpose()));
  EXPECT_EQ(repaired, repaired.transpose());
  const double smallest = SmallestEigenvalue(repaired);
  EXPECT_GT(smallest, 0.0);
  EXPECT_NEAR(smallest, options.repair_min_eigenvalue * 3.0, 1e-12);
  EXPECT_EQ(Eigen::LLT<Eigen::MatrixXd>(repaired).info(), Eigen::Success);
  // The positive part of the spectrum is kept.
  EXPECT_NEAR(repaired(2, 2), 1.0, 1e-12);
  EXPECT_NEAR(repaired(0, 0) + repaired(1, 1), 3.0 + smallest, 1e-12);
}

TEST(G2oReadTest, InformationWithoutPositiveEigenvalueIsNotRepaired) {
  G2oReadOptions options;
  options.repair_information = true;
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + "EDGE_SE2 0 1 1 0 0 0 0 0 0 0 0\n", &graph,
           nullptr, options);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "cannot be repaired"));
}

TEST(G2oReadTest, QuaternionFarFromUnitRefused) {
  PoseGraph graph;
  const Status status = Read(
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
      "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1.5\n" +
          Edge3("0 1", "1 0 0 0 0 0 1"),
      &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:2:", "quaternion of vertex 1 has norm 1.5"));
}

TEST(G2oReadTest, QuaternionNearUnitNormalized) {
  PoseGraph graph;
  // (0, 0, 0.6, 0.8) scaled by 1.0004, within the default 1e-3 tolerance.
  const Status status = Read(
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
      "VERTEX_SE3:QUAT 1 1 2 3 0 0 0.60024 0.80032\n" +
          Edge3("0 1", "1 0 0 0 0 0.60024 0.80032"),
      &graph);
  ASSERT_TRUE(status.ok()) << status.message();
  Eigen::VectorXd expected(7);
  expected << 1, 2, 3, 0, 0, 0.6, 0.8;
  ExpectNear(graph.vertices.at(1).value, expected, 1e-15);
  expected.head<3>() << 1, 0, 0;
  ExpectNear(graph.edges[0].measurement, expected, 1e-15);
  EXPECT_EQ(graph.pose_type(), VariableType::kPose3);
}

TEST(G2oReadTest, EdgeToUnknownVertex) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + Edge2("0 1") + Edge2("1 5"), &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:4:", "edge 1->5 refers to unknown vertex 5"));
}

TEST(G2oReadTest, DisconnectedVertex) {
  PoseGraph graph;
  const Status status = Read(std::string(kVertices2) +
                                 "VERTEX_SE2 2 2 0 0\n"
                                 "VERTEX_SE2 3 3 0 0\n" +
                                 Edge2("0 1") + Edge2("2 3"),
                             &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:3:", "vertex 2 is not connected to vertex 0"));
}

TEST(G2oReadTest, VertexWithoutEdge) {
  PoseGraph graph;
  const Status status = Read(
      std::string(kVertices2) + "VERTEX_SE2 2 2 0 0\n" + Edge2("0 1"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "vertex 2 has no edge"));
}

TEST(G2oReadTest, DisconnectedEdgesWithoutVertexLines) {
  PoseGraph graph;
  const Status status = Read(Edge2("0 1") + Edge2("2 3"), &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:2:", "vertex 2 is not connected to vertex 0"));
}

TEST(G2oReadTest, DuplicateVertex) {
  PoseGraph graph;
  const Status status = Read(
      std::string(kVertices2) + "VERTEX_SE2 0 5 5 0\n" + Edge2("0 1"), &graph);
  EXPECT_TRUE(IsErrorAt(
      status, "bad.g2o:3:", "duplicate vertex 0 (first defined on line 1)"));
}

TEST(G2oReadTest, UnknownTag) {
  PoseGraph graph;
  const Status status = Read(
      std::string(kVertices2) + Edge2("0 1") + "VERTEX_XY 7 1 1\n", &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:4:", "unknown tag 'VERTEX_XY'"));
}

TEST(G2oReadTest, SelfEdge) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + Edge2("0 1") + Edge2("1 1"), &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:4:", "edge 1->1 connects a vertex to itself"));
}

TEST(G2oReadTest, MixedSe2AndSe3) {
  PoseGraph graph;
  const Status status = Read(
      std::string(kVertices2) + Edge2("0 1") + Edge3("0 1", "1 0 0 0 0 0 1"),
      &graph);
  EXPECT_TRUE(
      IsErrorAt(status, "bad.g2o:4:", "mixes SE3 poses into a file of SE2"));
}

TEST(G2oReadTest, FixOfUnknownVertex) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + Edge2("0 1") + "FIX 0 9\n", &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:4:", "FIX of unknown vertex 9"));
}

TEST(G2oReadTest, EmptyInput) {
  PoseGraph graph;
  EXPECT_TRUE(
      IsErrorAt(Read("# nothing\n\n", &graph), "bad.g2o", "no VERTEX or EDGE"));
}

TEST(G2oReadTest, ErrorLeavesGraphAndSummaryEmpty) {
  PoseGraph graph;
  G2oReadSummary summary;
  ASSERT_TRUE(
      Read(std::string(kVertices2) + Edge2("0 1"), &graph, &summary).ok());
  ASSERT_EQ(graph.NumPoses(), 2);
  // The error is on the last line, after vertices and edges were gathered.
  EXPECT_FALSE(
      Read(std::string(kVertices2) + Edge2("0 1") + "BOGUS\n", &graph, &summary)
          .ok());
  EXPECT_TRUE(graph.vertices.empty());
  EXPECT_TRUE(graph.edges.empty());
  EXPECT_TRUE(graph.fixed.empty());
  EXPECT_EQ(summary.vertices, 0);
  EXPECT_TRUE(summary.initialization.empty());
}

TEST(G2oReadTest, InvalidOptionsRefused) {
  G2oReadOptions options;
  options.repair_min_eigenvalue = 0.0;
  PoseGraph graph;
  EXPECT_FALSE(
      Read(std::string(kVertices2) + Edge2("0 1"), &graph, nullptr, options)
          .ok());
}

// --- Accepted input
// ------------------------------------------------------------

TEST(G2oReadTest, CommentsBlankLinesAndWhitespaceAccepted) {
  PoseGraph graph;
  G2oReadSummary summary;
  const Status status = Read(
      "# a header comment\n"
      "\n"
      "   \n"
      "\t\n"
      "VERTEX_SE2 0 0 0 0\r\n"
      "   # an indented comment\n"
      "\tVERTEX_SE2  1\t1 0 0   \n"
      "#EDGE_SE2 0 1 commented out\n" +
          Edge2("0 1") + "FIX 0\n\n",
      &graph, &summary);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(summary.vertices, 2);
  EXPECT_EQ(summary.edges, 1);
  EXPECT_EQ(summary.fixed, 1);
  EXPECT_EQ(summary.repaired_informations, 0);
  EXPECT_EQ(summary.initialization, "file");
  EXPECT_EQ(graph.fixed, (std::set<Key>{0}));
  ExpectNear(graph.vertices.at(1).value, Eigen::Vector3d(1, 0, 0));
}

TEST(G2oReadTest, ValuesAndInformationStoredAsDocumented) {
  PoseGraph graph;
  const Status status = Read(
      "VERTEX_SE2 0 0 0 0\n"
      "VERTEX_SE2 1 1.5 -2 0.25\n"
      "EDGE_SE2 0 1 1 2 3 11 12 13 22 23 33\n",
      &graph);
  ASSERT_TRUE(status.ok()) << status.message();
  ExpectNear(graph.vertices.at(1).value, Eigen::Vector3d(1.5, -2, 0.25));
  const Edge& edge = graph.edges.at(0);
  EXPECT_EQ(edge.from, 0);
  EXPECT_EQ(edge.to, 1);
  ExpectNear(edge.measurement, Eigen::Vector3d(1, 2, 3));
  Eigen::Matrix3d expected;
  expected << 11, 12, 13, 12, 22, 23, 13, 23, 33;
  EXPECT_EQ(Eigen::MatrixXd(edge.information), Eigen::MatrixXd(expected));
}

TEST(G2oReadTest, Se3InformationUpperTriangleOrder) {
  PoseGraph graph;
  // Diagonal 1..6 and the (0, 5) and (3, 4) couplings.
  const Status status = Read(
      "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
      "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n"
      "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 "
      "1 0 0 0 0 0.1 2 0 0 0 0 3 0 0 0 4 0.2 0 5 0 6\n",
      &graph);
  ASSERT_TRUE(status.ok()) << status.message();
  const Eigen::MatrixXd& information = graph.edges.at(0).information;
  ASSERT_EQ(information.rows(), 6);
  for (int i = 0; i < 6; ++i) EXPECT_EQ(information(i, i), i + 1.0);
  EXPECT_EQ(information(0, 5), 0.1);
  EXPECT_EQ(information(5, 0), 0.1);
  EXPECT_EQ(information(3, 4), 0.2);
  EXPECT_EQ(information(4, 3), 0.2);
}

TEST(G2oReadTest, NonContiguousIdsStartingAtSeven) {
  PoseGraph graph;
  G2oReadSummary summary;
  const Status status = Read(
      "VERTEX_SE2 7 0 0 0\n"
      "VERTEX_SE2 42 2 0 0\n"
      "VERTEX_SE2 10 1 0 0\n" +
          Edge2("7 10") + Edge2("10 42") + Edge2("42 7", "-2 0 0"),
      &graph, &summary);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(graph.OrderedKeys(), (std::vector<Key>{7, 10, 42}));
  EXPECT_EQ(summary.edges, 3);
  EXPECT_EQ(summary.initialization, "file");
  ExpectNear(graph.vertices.at(42).value, Eigen::Vector3d(2, 0, 0));
}

TEST(G2oReadTest, NoVertexLinesInitializedByOdometry) {
  PoseGraph graph;
  G2oReadSummary summary;
  // Starts at id 3; the 4->5 step is given backwards, and 5->3 is a loop
  // closure.
  const Status status = Read(Edge2("3 4", "1 0 1.5707963267948966") +
                                 Edge2("5 4", "-2 0 0") + Edge2("5 3", "9 9 0"),
                             &graph, &summary);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(summary.initialization, "odometry");
  EXPECT_EQ(summary.vertices, 3);
  EXPECT_EQ(graph.pose_type(), VariableType::kPose2);
  ExpectNear(graph.vertices.at(3).value, Eigen::Vector3d(0, 0, 0));
  ExpectNear(graph.vertices.at(4).value, Eigen::Vector3d(1, 0, M_PI / 2));
  // Pose 5 is 2 m ahead of pose 4, which faces +y.
  ExpectNear(graph.vertices.at(5).value, Eigen::Vector3d(1, 2, M_PI / 2));
}

TEST(G2oReadTest, NoVertexLinesInitializedBySpanningTree) {
  PoseGraph graph;
  G2oReadSummary summary;
  // No edge between 0 and 1: the chain is broken, the tree goes 0 -> 2 -> 1.
  const Status status =
      Read(Edge2("0 2", "2 0 0") + Edge2("2 1", "0 1 0"), &graph, &summary);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(summary.initialization, "spanning_tree");
  ExpectNear(graph.vertices.at(0).value, Eigen::Vector3d(0, 0, 0));
  ExpectNear(graph.vertices.at(2).value, Eigen::Vector3d(2, 0, 0));
  ExpectNear(graph.vertices.at(1).value, Eigen::Vector3d(2, 1, 0));
}

// --- Writing
// -------------------------------------------------------------------

void ExpectSameGraph(const PoseGraph& a, const PoseGraph& b) {
  ASSERT_EQ(a.OrderedKeys(), b.OrderedKeys());
  for (const auto& [id, vertex] : a.vertices) {
    const Vertex& other = b.vertices.at(id);
    EXPECT_EQ(vertex.type, other.type);
    ExpectNear(vertex.value, other.value, 1e-9);
  }
  ASSERT_EQ(a.edges.size(), b.edges.size());
  for (size_t e = 0; e < a.edges.size(); ++e) {
    const Edge& x = a.edges[e];
    const Edge& y = b.edges[e];
    ASSERT_EQ(x.from, y.from) << "edge " << e;
    ASSERT_EQ(x.to, y.to) << "edge " << e;
    EXPECT_EQ(x.type, y.type);
    ExpectNear(x.measurement, y.measurement, 1e-9);
    ASSERT_EQ(x.information.rows(), y.information.rows());
    EXPECT_LE((x.information - y.information).cwiseAbs().maxCoeff(), 1e-9)
        << "edge " << e;
  }
  EXPECT_EQ(a.fixed, b.fixed);
}

void ExpectRoundTrip(const std::string& file, VariableType type) {
  PoseGraph first;
  G2oReadSummary summary;
  const Status status =
      ReadG2o(kDataDir + "/" + file, G2oReadOptions(), &first, &summary);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(first.pose_type(), type);
  EXPECT_EQ(summary.initialization, "file");
  PoseGraph second;
  const Status again =
      ReadG2oFromString(G2oToString(first), file, G2oReadOptions(), &second);
  ASSERT_TRUE(again.ok()) << again.message();
  ExpectSameGraph(first, second);
}

TEST(G2oWriteTest, RoundTripsIntel) {
  ExpectRoundTrip("intel.g2o", VariableType::kPose2);
}

TEST(G2oWriteTest, RoundTripsParkingGarage) {
  ExpectRoundTrip("parking-garage.g2o", VariableType::kPose3);
}

TEST(G2oWriteTest, WritesFullPrecisionAndFixLines) {
  PoseGraph graph;
  ASSERT_TRUE(Read("VERTEX_SE2 3 0.1 0.30000000000000004 -1e-300\n"
                   "VERTEX_SE2 1 0 0 0\n" +
                       Edge2("1 3", "0.1 0.2 3.141592653589793") + "FIX 3 1\n",
                   &graph)
                  .ok());
  const std::string text = G2oToString(graph);
  // Vertices by ascending id, then edges, then FIX lines.
  EXPECT_LT(text.find("VERTEX_SE2 1 "), text.find("VERTEX_SE2 3 "));
  EXPECT_LT(text.find("VERTEX_SE2 3 "), text.find("EDGE_SE2 1 3 "));
  EXPECT_LT(text.find("EDGE_SE2 1 3 "), text.find("FIX 1"));
  PoseGraph again;
  ASSERT_TRUE(Read(text, &again).ok());
  // Bit-exact: the writer prints each double so that it reads back identically.
  EXPECT_EQ(again.vertices.at(3).value, graph.vertices.at(3).value);
  EXPECT_EQ(again.edges.at(0).measurement, graph.edges.at(0).measurement);
  EXPECT_EQ(again.fixed, (std::set<Key>{1, 3}));
}

TEST(G2oWriteTest, WriteAndReadFile) {
  PoseGraph graph;
  ASSERT_TRUE(Read(std::string(kVertices2) + Edge2("0 1"), &graph).ok());
  const std::string path = ::testing::TempDir() + "/g2o_io_test_write.g2o";
  ASSERT_TRUE(WriteG2o(graph, path).ok());
  PoseGraph again;
  const Status status = ReadG2o(path, G2oReadOptions(), &again);
  ASSERT_TRUE(status.ok()) << status.message();
  ExpectSameGraph(graph, again);
  std::remove(path.c_str());
}

TEST(G2oWriteTest, WriteToUnwritablePathFails) {
  PoseGraph graph;
  ASSERT_TRUE(Read(std::string(kVertices2) + Edge2("0 1"), &graph).ok());
  const std::string path = "/nonexistent_directory_for_g2o_test/out.g2o";
  const Status status = WriteG2o(graph, path);
  EXPECT_TRUE(IsErrorAt(status, path, "cannot open"));
}

TEST(G2oReadFileTest, MissingFileFails) {
  PoseGraph graph;
  const std::string path = kDataDir + "/no_such_file.g2o";
  EXPECT_TRUE(
      IsErrorAt(ReadG2o(path, G2oReadOptions(), &graph), path, "cannot open"));
}

TEST(G2oReadFileTest, DirectoryFailsWithoutCrashing) {
  PoseGraph graph;
  EXPECT_FALSE(ReadG2o(kDataDir, G2oReadOptions(), &graph).ok());
}

TEST(G2oReadFileTest, ErrorsNameThePath) {
  const std::string path = ::testing::TempDir() + "/g2o_io_test_bad.g2o";
  FILE* file = std::fopen(path.c_str(), "w");
  ASSERT_NE(file, nullptr);
  std::fputs("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 0 0\n", file);
  std::fclose(file);
  PoseGraph graph;
  EXPECT_TRUE(IsErrorAt(ReadG2o(path, G2oReadOptions(), &graph),
                        path + ":2:", "VERTEX_SE2 expects 4 fields, got 3"));
  std::remove(path.c_str());
}

// --- Bundled datasets
// ----------------------------------------------------------

TEST(G2oDatasetTest, ManhattanHasNoVertexLinesAndChainsOdometry) {
  PoseGraph graph;
  G2oReadSummary summary;
  const Status status =
      ReadG2o(kDataDir + "/manhattan.g2o", G2oReadOptions(), &graph, &summary);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(summary.vertices, 3500);
  EXPECT_EQ(summary.edges, 5453);
  EXPECT_EQ(summary.initialization, "odometry");
  EXPECT_EQ(summary.repaired_informations, 0);
  EXPECT_EQ(graph.OrderedKeys().front(), 0);
  EXPECT_EQ(graph.OrderedKeys().back(), 3499);
  // The first line is "EDGE_SE2 0 1 1.030390 0.011350 -0.012958 ...".
  ExpectNear(graph.vertices.at(0).value, Eigen::Vector3d(0, 0, 0));
  ExpectNear(graph.vertices.at(1).value,
             Eigen::Vector3d(1.030390, 0.011350, -0.012958));
}

TEST(G2oDatasetTest, BundledFilesReadWithoutRepairs) {
  struct Expected {
    const char* file;
    int vertices;
    int edges;
  };
  for (const Expected& expected : {Expected{"intel.g2o", 1728, 2512},
                                   Expected{"parking-garage.g2o", 1661, 6275},
                                   Expected{"sphere2500.g2o", 2500, 4949},
                                   Expected{"smallGrid3D.g2o", 125, 297},
                                   Expected{"tinyGrid3D.g2o", 9, 11}}) {
    SCOPED_TRACE(expected.file);
    PoseGraph graph;
    G2oReadSummary summary;
    const Status status = ReadG2o(kDataDir + "/" + expected.file,
                                  G2oReadOptions(), &graph, &summary);
    ASSERT_TRUE(status.ok()) << status.message();
    EXPECT_EQ(summary.vertices, expected.vertices);
    EXPECT_EQ(summary.edges, expected.edges);
    EXPECT_EQ(summary.repaired_informations, 0);
    EXPECT_EQ(summary.initialization, "file");
  }
}

// --- One set of bounds with the server (datasets/value_bounds.h): what a file may
// hold is what the link accepts (the reader took 1e10 m and 1e19 information, which
// the server then refused mid-run).

TEST(G2oReadTest, CoordinateAboveTheLinkBoundRefused) {
  PoseGraph graph;
  EXPECT_TRUE(IsErrorAt(Read("VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 2e9 0 0\n" + Edge2("0 1"), &graph),
                        "bad.g2o:2:", "vertex 1[0]: magnitude above 1e+09"));
  EXPECT_TRUE(IsErrorAt(Read(std::string(kVertices2) + Edge2("0 1", "1 -3e9 0"), &graph),
                        "bad.g2o:3:", "edge 0->1.measurement[1]: magnitude above 1e+09"));
}

TEST(G2oReadTest, InformationAboveTheLinkBoundRefused) {
  PoseGraph graph;
  const Status status =
      Read(std::string(kVertices2) + "EDGE_SE2 0 1 1 0 0 1e19 0 0 1e19 0 1e19\n", &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:",
                        "edge 0->1.information: an entry of magnitude above 1e+18"));
}

// --- Memory bombs: a line past 1 MB is refused naming it before it is split, and a
// bad token is quoted to at most 80 characters.

TEST(G2oReadTest, LineLongerThanOneMegabyteRefused) {
  PoseGraph graph;
  const std::string fields(1 << 20, '1');
  const Status status = Read(std::string(kVertices2) + "EDGE_SE2 0 1 " + fields + "\n", &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "more than the 1048576 a g2o line may have"));
  EXPECT_LT(status.message().size(), 200u);
}

TEST(G2oReadTest, LongBadTokenQuotedShort) {
  PoseGraph graph;
  const std::string token = "1" + std::string(100000, 'x');
  Status status = Read(std::string(kVertices2) + Edge2("0 1", "1 " + token + " 0"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "...' (100001 characters)) is not a number"));
  EXPECT_LT(status.message().size(), 250u);
  status = Read(std::string(kVertices2) + Edge2(token + " 1"), &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:3:", "(100001 characters) is not an integer"));
  EXPECT_LT(status.message().size(), 250u);
  status = Read(token + " 0 0 0 0\n", &graph);
  EXPECT_TRUE(IsErrorAt(status, "bad.g2o:1:", "unknown tag '1xxx"));
  EXPECT_LT(status.message().size(), 400u);
}

}  // namespace
}  // namespace csslam
