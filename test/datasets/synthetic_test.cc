#include "datasets/synthetic.h"

#include <cmath>
#include <cstring>
#include <map>
#include <queue>
#include <set>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "datasets/pose_graph.h"
#include "datasets/pose_ops.h"
#include "factors/pose_math.h"

namespace csslam {
namespace {

bool BitwiseEqual(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), sizeof(double) * a.size()) == 0;
}

bool BitwiseEqual(const PoseGraph& a, const PoseGraph& b) {
  if (a.vertices.size() != b.vertices.size() || a.edges.size() != b.edges.size() ||
      a.fixed != b.fixed) {
    return false;
  }
  for (auto ia = a.vertices.begin(), ib = b.vertices.begin(); ia != a.vertices.end();
       ++ia, ++ib) {
    if (ia->first != ib->first || ia->second.type != ib->second.type ||
        !BitwiseEqual(ia->second.value, ib->second.value)) {
      return false;
    }
  }
  for (size_t k = 0; k < a.edges.size(); ++k) {
    const Edge& ea = a.edges[k];
    const Edge& eb = b.edges[k];
    if (ea.from != eb.from || ea.to != eb.to || ea.type != eb.type ||
        !BitwiseEqual(ea.measurement, eb.measurement) ||
        !BitwiseEqual(ea.information, eb.information)) {
      return false;
    }
  }
  return true;
}

bool IsOdometry(const Edge& edge) { return edge.to == edge.from + 1; }

int CountLoopClosures(const PoseGraph& graph) {
  int count = 0;
  for (const Edge& edge : graph.edges) count += IsOdometry(edge) ? 0 : 1;
  return count;
}

bool IsConnected(const PoseGraph& graph) {
  if (graph.vertices.empty()) return true;
  std::map<Key, std::vector<Key>> neighbours;
  for (const Edge& edge : graph.edges) {
    neighbours[edge.from].push_back(edge.to);
    neighbours[edge.to].push_back(edge.from);
  }
  std::set<Key> seen = {graph.vertices.begin()->first};
  std::queue<Key> frontier;
  frontier.push(graph.vertices.begin()->first);
  while (!frontier.empty()) {
    const Key key = frontier.front();
    frontier.pop();
    for (Key next : neighbours[key]) {
      if (seen.insert(next).second) frontier.push(next);
    }
  }
  return seen.size() == graph.vertices.size();
}

// The error of an edge at the given vertex values, written independently of the
// library's pose algebra (the docs/concepts.md convention, translation first):
//   SE(2): [R_i^T (t_j - t_i) - t_ij ; wrap(th_j - th_i - th_ij)]
//   SE(3): [R_i^T (p_j - p_i) - p_ij ; 2 vec(q_ij^-1 q_i^-1 q_j)]
Eigen::VectorXd Residual(const Edge& edge, const Eigen::VectorXd& xi,
                         const Eigen::VectorXd& xj) {
  const Eigen::VectorXd& z = edge.measurement;
  if (edge.type == VariableType::kPose2) {
    const Eigen::Rotation2Dd ri(xi[2]);
    Eigen::VectorXd e(3);
    e.head<2>() = ri.inverse() * (xj.head<2>() - xi.head<2>()) - z.head<2>();
    e[2] = WrapAngle(xj[2] - xi[2] - z[2]);
    return e;
  }
  const Eigen::Quaterniond qi(xi[6], xi[3], xi[4], xi[5]);
  const Eigen::Quaterniond qj(xj[6], xj[3], xj[4], xj[5]);
  const Eigen::Quaterniond qij(z[6], z[3], z[4], z[5]);
  Eigen::VectorXd e(6);
  e.head<3>() = qi.conjugate() * (xj.head<3>() - xi.head<3>()) - z.head<3>();
  e.tail<3>() = 2.0 * (qij.conjugate() * qi.conjugate() * qj).vec();
  return e;
}

// Mean of e^T Omega e over the edges, in total and for the translation and
// rotation blocks alone (Omega is block diagonal here).
struct Chi2 {
  double total = 0.0;
  double translation = 0.0;
  double rotation = 0.0;
};

Chi2 MeanChi2(const PoseGraph& graph) {
  Chi2 chi2;
  for (const Edge& edge : graph.edges) {
    const Eigen::VectorXd e = Residual(edge, graph.vertices.at(edge.from).value,
                                       graph.vertices.at(edge.to).value);
    const int t = edge.type == VariableType::kPose2 ? 2 : 3;
    const int r = static_cast<int>(e.size()) - t;
    chi2.total += e.dot(edge.information * e);
    chi2.translation +=
        e.head(t).dot(edge.information.topLeftCorner(t, t) * e.head(t));
    chi2.rotation += e.tail(r).dot(edge.information.bottomRightCorner(r, r) * e.tail(r));
  }
  const double n = static_cast<double>(graph.edges.size());
  chi2.total /= n;
  chi2.translation /= n;
  chi2.rotation /= n;
  return chi2;
}

// Checks what every generated graph must satisfy; `max_loops` per pose.
void ExpectWellFormed(const PoseGraph& graph, int poses, VariableType type,
                      int max_loops) {
  ASSERT_EQ(graph.NumPoses(), poses);
  Key expected_key = 0;
  for (const auto& [key, vertex] : graph.vertices) {
    EXPECT_EQ(key, expected_key++);
    EXPECT_EQ(vertex.type, type);
    ASSERT_EQ(vertex.value.size(), AmbientSize(type));
    EXPECT_TRUE(vertex.value.allFinite());
    if (type == VariableType::kPose3) {
      EXPECT_NEAR(vertex.value.tail<4>().norm(), 1.0, 1e-12) << "vertex " << key;
    }
  }
  EXPECT_TRUE(graph.fixed.empty());

  std::set<Key> touched;
  std::map<Key, int> loops_into;
  Key next_odometry_to = 1;
  for (const Edge& edge : graph.edges) {
    ASSERT_TRUE(graph.vertices.count(edge.from)) << edge.from;
    ASSERT_TRUE(graph.vertices.count(edge.to)) << edge.to;
    EXPECT_LT(edge.from, edge.to);
    EXPECT_EQ(edge.type, type);
    ASSERT_EQ(edge.measurement.size(), AmbientSize(type));
    ASSERT_EQ(edge.information.rows(), TangentSize(type));
    ASSERT_EQ(edge.information.cols(), TangentSize(type));
    EXPECT_TRUE(edge.measurement.allFinite());
    if (type == VariableType::kPose3) {
      EXPECT_NEAR(edge.measurement.tail<4>().norm(), 1.0, 1e-12);
    }
    if (IsOdometry(edge)) {
      // Odometry edges come in time order, one per pose after the first.
      EXPECT_EQ(edge.to, next_odometry_to++);
    } else {
      // A loop closure arrives right after the odometry edge into its pose.
      EXPECT_EQ(edge.to, next_odometry_to - 1);
      ++loops_into[edge.to];
    }
    touched.insert(edge.from);
    touched.insert(edge.to);
  }
  EXPECT_EQ(next_odometry_to, poses);
  if (poses > 1) {
    EXPECT_EQ(static_cast<int>(touched.size()), poses);
  }
  EXPECT_TRUE(IsConnected(graph));
  for (const auto& [key, count] : loops_into) EXPECT_LE(count, max_loops) << key;
}

ManhattanOptions Manhattan(int poses, std::uint64_t seed) {
  ManhattanOptions options;
  options.poses = poses;
  options.seed = seed;
  return options;
}

Grid3dOptions Grid3d(int poses, std::uint64_t seed) {
  Grid3dOptions options;
  options.poses = poses;
  options.seed = seed;
  return options;
}

TEST(SyntheticTest, ManhattanIsDeterministicForASeed) {
  PoseGraph truth_a, truth_b, truth_c;
  const PoseGraph a = GenerateManhattan(Manhattan(500, 7), &truth_a);
  const PoseGraph b = GenerateManhattan(Manhattan(500, 7), &truth_b);
  const PoseGraph c = GenerateManhattan(Manhattan(500, 8), &truth_c);
  EXPECT_TRUE(BitwiseEqual(a, b));
  EXPECT_TRUE(BitwiseEqual(truth_a, truth_b));
  EXPECT_FALSE(BitwiseEqual(a, c));
  EXPECT_FALSE(BitwiseEqual(truth_a, truth_c));
}

TEST(SyntheticTest, Grid3dIsDeterministicForASeed) {
  PoseGraph truth_a, truth_b;
  const PoseGraph a = GenerateGrid3d(Grid3d(400, 7), &truth_a);
  const PoseGraph b = GenerateGrid3d(Grid3d(400, 7), &truth_b);
  const PoseGraph c = GenerateGrid3d(Grid3d(400, 8));
  EXPECT_TRUE(BitwiseEqual(a, b));
  EXPECT_TRUE(BitwiseEqual(truth_a, truth_b));
  EXPECT_FALSE(BitwiseEqual(a, c));
}

TEST(SyntheticTest, ManhattanIsWellFormed) {
  for (int poses : {1, 2, 200, 1000}) {
    SCOPED_TRACE(poses);
    PoseGraph truth;
    const ManhattanOptions options = Manhattan(poses, 3);
    const PoseGraph graph = GenerateManhattan(options, &truth);
    ExpectWellFormed(graph, poses, VariableType::kPose2,
                     options.max_loop_closures_per_pose);
    ExpectWellFormed(truth, poses, VariableType::kPose2,
                     options.max_loop_closures_per_pose);
  }
}

TEST(SyntheticTest, Grid3dIsWellFormed) {
  for (int poses : {1, 2, 200, 1000}) {
    SCOPED_TRACE(poses);
    PoseGraph truth;
    const Grid3dOptions options = Grid3d(poses, 3);
    const PoseGraph graph = GenerateGrid3d(options, &truth);
    ExpectWellFormed(graph, poses, VariableType::kPose3,
                     options.max_loop_closures_per_pose);
    ExpectWellFormed(truth, poses, VariableType::kPose3,
                     options.max_loop_closures_per_pose);
  }
}

TEST(SyntheticTest, LongRunsCloseLoops) {
  for (std::uint64_t seed : {1, 2, 3}) {
    EXPECT_GT(CountLoopClosures(GenerateManhattan(Manhattan(200, seed))), 0);
    EXPECT_GT(CountLoopClosures(GenerateGrid3d(Grid3d(200, seed))), 0);
  }
}

TEST(SyntheticTest, GroundTruthSharesTheEdgesAndNoisyVerticesFollowOdometry) {
  for (bool three_d : {false, true}) {
    SCOPED_TRACE(three_d);
    PoseGraph truth;
    const PoseGraph graph = three_d ? GenerateGrid3d(Grid3d(300, 5), &truth)
                                    : GenerateManhattan(Manhattan(300, 5), &truth);
    const VariableType type = graph.pose_type();
    ASSERT_EQ(truth.edges.size(), graph.edges.size());
    for (size_t k = 0; k < graph.edges.size(); ++k) {
      EXPECT_EQ(truth.edges[k].from, graph.edges[k].from);
      EXPECT_EQ(truth.edges[k].to, graph.edges[k].to);
      EXPECT_TRUE(BitwiseEqual(truth.edges[k].measurement, graph.edges[k].measurement));
    }
    EXPECT_TRUE(BitwiseEqual(graph.vertices.at(0).value, IdentityPose(type)));
    EXPECT_TRUE(BitwiseEqual(truth.vertices.at(0).value, IdentityPose(type)));
    Eigen::VectorXd composed = IdentityPose(type);
    for (const Edge& edge : graph.edges) {
      if (!IsOdometry(edge)) continue;
      composed = ComposePoses(type, composed, edge.measurement);
      EXPECT_TRUE(BitwiseEqual(graph.vertices.at(edge.to).value, composed))
          << edge.to;
    }
    // The noise is real: the noisy vertices drift away from the truth.
    EXPECT_GT((Translation(type, graph.vertices.at(299).value) -
               Translation(type, truth.vertices.at(299).value))
                  .norm(),
              1e-3);
  }
}

TEST(SyntheticTest, InformationIsTheDiagonalOfTheSigmas) {
  ManhattanOptions manhattan = Manhattan(50, 1);
  manhattan.sigma_translation = 0.1;
  manhattan.sigma_rotation = 0.02;
  Eigen::VectorXd expected2(3);
  expected2 << 100.0, 100.0, 2500.0;
  for (const Edge& edge : GenerateManhattan(manhattan).edges) {
    EXPECT_TRUE(edge.information.isApprox(Eigen::MatrixXd(expected2.asDiagonal())));
  }
  Grid3dOptions grid = Grid3d(50, 1);
  grid.sigma_translation = 0.1;
  grid.sigma_rotation = 0.02;
  Eigen::VectorXd expected3(6);
  expected3 << 100.0, 100.0, 100.0, 2500.0, 2500.0, 2500.0;
  for (const Edge& edge : GenerateGrid3d(grid).edges) {
    EXPECT_TRUE(edge.information.isApprox(Eigen::MatrixXd(expected3.asDiagonal())));
  }
}

// At the true poses, e^T Omega e is chi-squared with the tangent dimension's degrees
// of freedom if (and only if, on average) the noise is what the information claims.
// Over ~2500 edges the mean's standard error is ~2% (SE(2)) or ~1% (SE(3)).
TEST(SyntheticTest, NoiseMatchesTheInformation) {
  for (std::uint64_t seed : {1, 2}) {
    PoseGraph truth2, truth3;
    GenerateManhattan(Manhattan(2000, seed), &truth2);
    GenerateGrid3d(Grid3d(2000, seed), &truth3);
    const Chi2 chi2 = MeanChi2(truth2);
    const Chi2 chi3 = MeanChi2(truth3);
    EXPECT_NEAR(chi2.total, 3.0, 0.3);
    EXPECT_NEAR(chi2.translation, 2.0, 0.2);
    EXPECT_NEAR(chi2.rotation, 1.0, 0.15);
    EXPECT_NEAR(chi3.total, 6.0, 0.6);
    EXPECT_NEAR(chi3.translation, 3.0, 0.3);
    EXPECT_NEAR(chi3.rotation, 3.0, 0.3);
  }
}

TEST(SyntheticTest, ManhattanTruthStaysOnTheGrid) {
  ManhattanOptions options = Manhattan(3000, 11);
  options.grid_size = 6;  // small, so that the borders are hit often
  options.step_length = 2.0;
  PoseGraph truth;
  GenerateManhattan(options, &truth);
  const double limit = options.step_length * (options.grid_size - 1);
  Eigen::VectorXd previous;
  for (const auto& [key, vertex] : truth.vertices) {
    const Eigen::VectorXd& x = vertex.value;
    EXPECT_GE(x[0], 0.0) << key;
    EXPECT_LE(x[0], limit) << key;
    EXPECT_GE(x[1], 0.0) << key;
    EXPECT_LE(x[1], limit) << key;
    EXPECT_DOUBLE_EQ(x[0] / options.step_length, std::round(x[0] / options.step_length));
    EXPECT_DOUBLE_EQ(x[1] / options.step_length, std::round(x[1] / options.step_length));
    const double quarter_turns = x[2] / (M_PI / 2);
    EXPECT_NEAR(quarter_turns, std::round(quarter_turns), 1e-12) << key;
    if (key > 0) {
      // One step, along the new heading.
      const Eigen::Vector2d step = x.head<2>() - previous.head<2>();
      EXPECT_NEAR(step.norm(), options.step_length, 1e-12) << key;
      EXPECT_NEAR(step.x(), options.step_length * std::cos(x[2]), 1e-12) << key;
      EXPECT_NEAR(step.y(), options.step_length * std::sin(x[2]), 1e-12) << key;
    }
    previous = x;
  }
}

TEST(SyntheticTest, Grid3dTruthStaysOnTheLattice) {
  const Grid3dOptions options = Grid3d(1000, 4);
  PoseGraph truth;
  GenerateGrid3d(options, &truth);
  const double limit = options.spacing * (options.grid_size - 1);
  std::set<std::vector<long>> cells;
  Eigen::VectorXd previous;
  for (const auto& [key, vertex] : truth.vertices) {
    const Eigen::VectorXd& x = vertex.value;
    for (int k = 0; k < 3; ++k) {
      EXPECT_GE(x[k], 0.0);
      EXPECT_LE(x[k], limit);
      EXPECT_DOUBLE_EQ(x[k], std::round(x[k]));
    }
    cells.insert({std::lround(x[0]), std::lround(x[1]), std::lround(x[2])});
    // Yaw only: a rotation about z.
    EXPECT_EQ(x[3], 0.0);
    EXPECT_EQ(x[4], 0.0);
    if (key > 0) {
      EXPECT_NEAR((x.head<3>() - previous.head<3>()).norm(), options.spacing, 1e-12);
    }
    previous = x;
  }
  // 1000 poses cover the whole 5^3 lattice several times.
  EXPECT_EQ(static_cast<int>(cells.size()),
            options.grid_size * options.grid_size * options.grid_size);
}

TEST(SyntheticTest, Grid3dCanKeepIdentityOrientations) {
  Grid3dOptions options = Grid3d(300, 4);
  options.yaw_follows_motion = false;
  PoseGraph truth;
  GenerateGrid3d(options, &truth);
  for (const auto& [key, vertex] : truth.vertices) {
    EXPECT_TRUE(BitwiseEqual(vertex.value.tail<4>(), Eigen::Vector4d(0, 0, 0, 1)));
  }
  EXPECT_NEAR(MeanChi2(truth).total, 6.0, 1.0);
}

TEST(SyntheticTest, LoopClosuresJoinPosesAtTheSameCell) {
  for (bool three_d : {false, true}) {
    PoseGraph truth;
    three_d ? GenerateGrid3d(Grid3d(1000, 9), &truth)
            : GenerateManhattan(Manhattan(1000, 9), &truth);
    const VariableType type = truth.pose_type();
    int loops = 0;
    for (const Edge& edge : truth.edges) {
      if (IsOdometry(edge)) continue;
      ++loops;
      EXPECT_LT(edge.from, edge.to - 1);
      EXPECT_NEAR((Translation(type, truth.vertices.at(edge.from).value) -
                   Translation(type, truth.vertices.at(edge.to).value))
                      .norm(),
                  0.0, 1e-12);
    }
    EXPECT_GT(loops, 0);
  }
}

TEST(SyntheticTest, LoopClosureOptionsAreHonoured) {
  ManhattanOptions none = Manhattan(1000, 2);
  none.loop_closure_probability = 0.0;
  PoseGraph truth_none;
  EXPECT_EQ(CountLoopClosures(GenerateManhattan(none, &truth_none)), 0);

  // With certain acceptance and one closure per pose, exactly the poses at a
  // previously visited cell (other than the previous pose's) get one.
  ManhattanOptions one = none;
  one.loop_closure_probability = 1.0;
  one.max_loop_closures_per_pose = 1;
  PoseGraph truth_one;
  const PoseGraph graph = GenerateManhattan(one, &truth_one);
  std::set<std::pair<long, long>> visited;
  int revisits = 0;
  for (const auto& [key, vertex] : truth_one.vertices) {
    const std::pair<long, long> cell(std::lround(vertex.value[0]),
                                     std::lround(vertex.value[1]));
    revisits += visited.count(cell) ? 1 : 0;
    visited.insert(cell);
  }
  EXPECT_GT(revisits, 0);
  EXPECT_EQ(CountLoopClosures(graph), revisits);
  // Each closure goes to the oldest earlier visit.
  for (const Edge& edge : graph.edges) {
    if (IsOdometry(edge)) continue;
    const Eigen::Vector2d cell = truth_one.vertices.at(edge.to).value.head<2>();
    for (Key j = 0; j < edge.from; ++j) {
      EXPECT_GT((truth_one.vertices.at(j).value.head<2>() - cell).norm(), 0.5);
    }
  }

  // The true trajectory depends on the seed and the motion options only.
  for (const auto& [key, vertex] : truth_none.vertices) {
    EXPECT_TRUE(BitwiseEqual(vertex.value, truth_one.vertices.at(key).value)) << key;
  }
}

// The edge structure depends only on uniform draws from std::mt19937_64 (no libm),
// so these counts hold on every platform; a change flags a changed generator, which
// would silently change every generated benchmark file.
TEST(SyntheticTest, GoldenStructure) {
  constexpr int kGoldenManhattanLoops = 4775;
  constexpr int kGoldenGrid3dLoops = 1266;
  const PoseGraph manhattan = GenerateManhattan(Manhattan(3500, 1));
  const PoseGraph grid = GenerateGrid3d(Grid3d(1000, 1));
  EXPECT_EQ(manhattan.edges.size(), 3499u + CountLoopClosures(manhattan));
  EXPECT_EQ(CountLoopClosures(manhattan), kGoldenManhattanLoops);
  EXPECT_EQ(CountLoopClosures(grid), kGoldenGrid3dLoops);
}

TEST(SyntheticDeathTest, RefusesADegenerateGrid) {
  ManhattanOptions manhattan = Manhattan(10, 1);
  manhattan.grid_size = 1;
  EXPECT_DEATH(GenerateManhattan(manhattan), "nowhere to move");
  Grid3dOptions grid = Grid3d(10, 1);
  grid.sigma_rotation = 0.0;
  EXPECT_DEATH(GenerateGrid3d(grid), "sigma_rotation");
}

}  // namespace
}  // namespace csslam
