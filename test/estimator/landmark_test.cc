// Landmarks: the point and pixel observation factors against numeric derivatives and
// an independent geometric computation, their g2o lines, their arrival in the step
// stream, and the marginal with landmarks in the boundary against a dense reference
// built from numeric Jacobians.

#include <memory>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "estimator/graph_problem.h"
#include "estimator/initial_values.h"
#include "estimator/marginalization.h"
#include "factors/cost_functions.h"
#include "factors/pose_manifolds.h"
#include "test/numeric_jacobian.h"
#include "test/random_pose.h"

namespace csslam {
namespace {

constexpr VariableType kSe3 = VariableType::kPose3;
constexpr VariableType kXyz = VariableType::kPoint3;

Eigen::MatrixXd RandomInformation(int n, std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd a = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return u(*rng); });
  return a * a.transpose() + n * Eigen::MatrixXd::Identity(n, n);
}

Eigen::VectorXd RandomPoint(std::mt19937* rng, double scale = 3.0) {
  std::uniform_real_distribution<double> u(-scale, scale);
  return Eigen::Vector3d(u(*rng), u(*rng), u(*rng));
}

// The point in the sensor frame by rotation matrices, independently of the factor's
// quaternion code: S⁻¹ (T⁻¹ p).
Eigen::Vector3d InSensorByMatrices(const Eigen::VectorXd& pose, const Eigen::VectorXd& sensor,
                                   const Eigen::VectorXd& point) {
  auto to_matrix = [](const Eigen::VectorXd& x) {
    Eigen::Matrix4d t = Eigen::Matrix4d::Identity();
    t.topLeftCorner<3, 3>() =
        Eigen::Quaterniond(x[6], x[3], x[4], x[5]).normalized().toRotationMatrix();
    t.topRightCorner<3, 1>() = x.head<3>();
    return t;
  };
  const Eigen::Matrix4d world_from_sensor = to_matrix(pose) * to_matrix(sensor);
  const Eigen::Vector4d p(point[0], point[1], point[2], 1.0);
  return (world_from_sensor.inverse() * p).head<3>();
}

Eigen::VectorXd Evaluate(const ceres::CostFunction& cost, const Eigen::VectorXd& pose,
                         const Eigen::VectorXd& point, bool* ok = nullptr) {
  const double* parameters[] = {pose.data(), point.data()};
  Eigen::VectorXd r(cost.num_residuals());
  const bool evaluated = cost.Evaluate(parameters, r.data(), nullptr);
  if (ok != nullptr) *ok = evaluated;
  return r;
}

TEST(PointObservationTest, JacobiansMatchNumericDifferentiation) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd sensor = RandomPose(kSe3, &rng, 0.3);
    std::unique_ptr<ceres::CostFunction> cost(MakePointObservationCost(
        RandomPoint(&rng), RandomInformation(3, &rng), trial % 2 == 0 ? sensor : Eigen::VectorXd()));
    EXPECT_LT(MaxTangentJacobianError(*cost, {kSe3, kXyz},
                                      {RandomPose(kSe3, &rng), RandomPoint(&rng)}),
              1e-7);
  }
}

TEST(PointObservationTest, CostIsHalfMahalanobisOfTheSensorFrameError) {
  std::mt19937 rng(8);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd pose = RandomPose(kSe3, &rng);
    const Eigen::VectorXd sensor = RandomPose(kSe3, &rng, 0.3);
    const Eigen::VectorXd point = RandomPoint(&rng);
    const Eigen::VectorXd z = RandomPoint(&rng);
    const Eigen::MatrixXd information = RandomInformation(3, &rng);
    std::unique_ptr<ceres::CostFunction> cost(
        MakePointObservationCost(z, information, sensor));
    const Eigen::VectorXd r = Evaluate(*cost, pose, point);
    const Eigen::Vector3d e = InSensorByMatrices(pose, sensor, point) - z;
    EXPECT_NEAR(0.5 * r.squaredNorm(), 0.5 * e.dot(information * e),
                1e-9 * (1.0 + e.dot(information * e)));
    // Zero exactly at the observation the geometry predicts.
    std::unique_ptr<ceres::CostFunction> exact(MakePointObservationCost(
        InSensorByMatrices(pose, sensor, point), information, sensor));
    EXPECT_LT(Evaluate(*exact, pose, point).norm(), 1e-9);
  }
}

// A random pose, camera offset and point in front of that camera (depth >= 0.5 m).
struct VisibleCase {
  Eigen::VectorXd pose, sensor, point;
  Eigen::Vector3d in_camera;
};
VisibleCase RandomVisibleCase(std::mt19937* rng) {
  for (int trial = 0; trial < 1000; ++trial) {
    VisibleCase c{RandomPose(kSe3, rng), RandomPose(kSe3, rng, 0.2), RandomPoint(rng, 6.0),
                  Eigen::Vector3d::Zero()};
    c.in_camera = InSensorByMatrices(c.pose, c.sensor, c.point);
    if (c.in_camera[2] >= 0.5) return c;
  }
  ADD_FAILURE() << "no visible case in 1000 draws";
  return VisibleCase{};
}

TEST(PixelProjectionTest, JacobiansMatchNumericDifferentiation) {
  std::mt19937 rng(9);
  const Eigen::Vector4d k(460.0, 455.0, 320.0, 240.0);
  for (int tested = 0; tested < 20; ++tested) {
    const VisibleCase c = RandomVisibleCase(&rng);
    std::unique_ptr<ceres::CostFunction> cost(MakePixelProjectionCost(
        Eigen::Vector2d(300.0, 200.0), RandomInformation(2, &rng), c.sensor, k));
    // Pixels are large numbers: a relative tolerance on a larger step.
    EXPECT_LT(MaxTangentJacobianError(*cost, {kSe3, kXyz}, {c.pose, c.point}, 1e-6), 1e-5);
  }
}

TEST(PixelProjectionTest, ResidualIsThePinholeReprojectionError) {
  std::mt19937 rng(10);
  const Eigen::Vector4d k(460.0, 455.0, 320.0, 240.0);
  for (int tested = 0; tested < 20; ++tested) {
    const VisibleCase v = RandomVisibleCase(&rng);
    const Eigen::Vector3d& c = v.in_camera;
    const Eigen::Vector2d projected(k[0] * c[0] / c[2] + k[2], k[1] * c[1] / c[2] + k[3]);
    const Eigen::Vector2d z = projected + Eigen::Vector2d(1.5, -0.5);
    std::unique_ptr<ceres::CostFunction> cost(
        MakePixelProjectionCost(z, Eigen::Matrix2d::Identity(), v.sensor, k));
    EXPECT_LT((Evaluate(*cost, v.pose, v.point) - (projected - z)).norm(), 1e-8);
  }
}

TEST(PixelProjectionTest, PointBehindTheCameraFailsTheEvaluation) {
  const Eigen::VectorXd pose = IdentityPose(kSe3);
  std::unique_ptr<ceres::CostFunction> cost(MakePixelProjectionCost(
      Eigen::Vector2d(320, 240), Eigen::Matrix2d::Identity(), Eigen::VectorXd(),
      Eigen::Vector4d(460, 460, 320, 240)));
  bool ok = true;
  Evaluate(*cost, pose, Eigen::Vector3d(0.1, 0.2, -1.0), &ok);
  EXPECT_FALSE(ok);
  Evaluate(*cost, pose, Eigen::Vector3d(0.1, 0.2, 1.0), &ok);
  EXPECT_TRUE(ok);
}

// A small SE(3) graph with landmarks: poses 0..3 on odometry, landmarks 10..13, each
// seen from two or more poses, one through a pixel camera with an offset.
PoseGraph SmallLandmarkGraph() {
  std::mt19937 rng(11);
  PoseGraph graph;
  std::vector<Eigen::VectorXd> poses;
  for (int i = 0; i < 4; ++i) {
    Eigen::VectorXd p = IdentityPose(kSe3);
    p[0] = i;
    p.segment<4>(3) = Eigen::Quaterniond(Eigen::AngleAxisd(0.1 * i, Eigen::Vector3d::UnitZ()))
                          .coeffs();
    poses.push_back(p);
    graph.vertices[i] = Vertex{kSe3, p};
  }
  for (int i = 0; i < 4; ++i) {
    graph.vertices[10 + i] = Vertex{kXyz, Eigen::Vector3d(1.0 + i, 0.5 * i - 0.7, 4.0)};
  }
  auto add = [&](Edge edge) {
    edge.id = static_cast<std::int64_t>(graph.edges.size());
    edge.type = kSe3;
    graph.edges.push_back(std::move(edge));
  };
  for (int i = 0; i + 1 < 4; ++i) {
    Edge e;
    e.from = i;
    e.to = i + 1;
    e.measurement = BetweenPoses(kSe3, poses[i], poses[i + 1]);
    e.information = RandomInformation(6, &rng);
    add(e);
  }
  Eigen::VectorXd camera(7);
  camera << 0.05, 0.0, 0.1, -0.5, 0.5, -0.5, 0.5;  // body x forward -> camera z
  camera.segment<4>(3).normalize();
  const Eigen::Vector4d k(460, 460, 320, 240);
  for (int l = 0; l < 4; ++l) {
    for (int i = l / 2; i < 4; i += 1 + l % 2) {
      Edge e;
      e.from = i;
      e.to = 10 + l;
      const Eigen::VectorXd& point = graph.vertices[10 + l].value;
      if (l == 3) {
        e.kind = EdgeKind::kPixel;
        e.sensor_offset = camera;
        e.intrinsics = k;
        const Eigen::Vector3d c = InSensorByMatrices(poses[i], camera, point);
        e.measurement = Eigen::Vector2d(k[0] * c[0] / c[2] + k[2], k[1] * c[1] / c[2] + k[3]);
        e.information = RandomInformation(2, &rng);
      } else {
        e.kind = EdgeKind::kPosePoint;
        e.measurement = InSensorByMatrices(poses[i], IdentityPose(kSe3), point);
        e.information = RandomInformation(3, &rng);
      }
      add(e);
    }
  }
  return graph;
}

void ExpectSameGraph(const PoseGraph& a, const PoseGraph& b) {
  ASSERT_EQ(a.vertices.size(), b.vertices.size());
  for (const auto& [key, vertex] : a.vertices) {
    ASSERT_EQ(b.vertices.count(key), 1u) << key;
    EXPECT_EQ(b.vertices.at(key).type, vertex.type) << key;
    // The reader renormalizes quaternions that are unit only to rounding.
    EXPECT_LT((b.vertices.at(key).value - vertex.value).cwiseAbs().maxCoeff(), 1e-15) << key;
  }
  ASSERT_EQ(a.edges.size(), b.edges.size());
  for (size_t e = 0; e < a.edges.size(); ++e) {
    const Edge& x = a.edges[e];
    const Edge& y = b.edges[e];
    EXPECT_EQ(x.from, y.from);
    EXPECT_EQ(x.to, y.to);
    EXPECT_EQ(x.kind, y.kind) << e;
    EXPECT_EQ(x.measurement, y.measurement) << e;
    EXPECT_EQ(x.information, y.information) << e;
    EXPECT_EQ(x.sensor_offset, y.sensor_offset) << e;
    EXPECT_EQ(x.intrinsics, y.intrinsics) << e;
  }
}

TEST(LandmarkG2oTest, WriteThenReadIsExact) {
  const PoseGraph graph = SmallLandmarkGraph();
  const std::string text = G2oToString(graph);
  EXPECT_NE(text.find("VERTEX_TRACKXYZ 10 "), std::string::npos);
  EXPECT_NE(text.find("EDGE_SE3_TRACKXYZ 0 10 "), std::string::npos);
  EXPECT_NE(text.find("PARAMS_CAMERACALIB "), std::string::npos);
  EXPECT_NE(text.find("PARAMS_SE3OFFSET "), std::string::npos);
  PoseGraph read;
  const Status status = ReadG2oFromString(text, "mem.g2o", G2oReadOptions(), &read);
  ASSERT_TRUE(status.ok()) << status.message();
  ExpectSameGraph(graph, read);
  EXPECT_EQ(read.NumPoses(), 4);
  EXPECT_EQ(read.NumLandmarks(), 4);
  EXPECT_EQ(read.OrderedKeys(), (std::vector<Key>{0, 1, 2, 3}));
}

// Reads `text` and expects an error containing every one of `parts`.
void ExpectError(const std::string& text, const std::vector<std::string>& parts) {
  PoseGraph graph;
  const Status status = ReadG2oFromString(text, "bad.g2o", G2oReadOptions(), &graph);
  ASSERT_FALSE(status.ok()) << text;
  for (const std::string& part : parts) {
    EXPECT_NE(status.message().find(part), std::string::npos)
        << "'" << status.message() << "' lacks '" << part << "'";
  }
  EXPECT_TRUE(graph.vertices.empty());
}

const char kPoses[] =
    "VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1\n"
    "VERTEX_SE3:QUAT 1 1 0 0 0 0 0 1\n"
    "EDGE_SE3:QUAT 0 1 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n"
    "PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1\n";

TEST(LandmarkG2oTest, MalformedLinesNameFileLineAndWhat) {
  const std::string point = "VERTEX_TRACKXYZ 5 1 2 3\n";
  const std::string obs = "EDGE_SE3_TRACKXYZ 0 5 0 1 2 3 1 0 0 1 0 1\n";
  const std::string obs1 = "EDGE_SE3_TRACKXYZ 1 5 0 0 2 3 1 0 0 1 0 1\n";
  // The good file reads.
  PoseGraph ok;
  ASSERT_TRUE(ReadG2oFromString(kPoses + point + obs + obs1, "ok.g2o", G2oReadOptions(), &ok)
                  .ok());
  EXPECT_EQ(ok.edges[1].kind, EdgeKind::kPosePoint);
  EXPECT_EQ(ok.edges[1].sensor_offset.size(), 0);  // identity offset
  ExpectError(kPoses + point + "EDGE_SE3_TRACKXYZ 0 5 0 1 2 3 1 0 0 1 0\n",
              {"bad.g2o:6:", "EDGE_SE3_TRACKXYZ expects 12 fields, got 11"});
  ExpectError(kPoses + point + "EDGE_SE3_TRACKXYZ 0 5 7 1 2 3 1 0 0 1 0 1\n",
              {"bad.g2o:6:", "unknown parameter 7"});
  ExpectError(kPoses + point + "EDGE_SE3_TRACKXYZ 0 5 0 1 nan 3 1 0 0 1 0 1\n",
              {"bad.g2o:6:", "NaN"});
  ExpectError(kPoses + point + "EDGE_SE3_TRACKXYZ 0 5 0 1 2 3 1 0 0 -1 0 1\n",
              {"bad.g2o:6:", "not positive definite"});
  ExpectError(kPoses + point + "EDGE_SE3_TRACKXYZ 0 1 0 1 2 3 1 0 0 1 0 1\n",
              {"bad.g2o:6:", "from a pose to a landmark"});
  ExpectError(kPoses + point +
                  "EDGE_SE3:QUAT 0 5 1 0 0 0 0 0 1 1 0 0 0 0 0 1 0 0 0 0 1 0 0 0 1 0 0 1 0 1\n",
              {"bad.g2o:6:", "touches landmark 5"});
  ExpectError(kPoses + point + "EDGE_SE3_XYZ_PIXEL 0 5 0 320 240 1 0 1\n",
              {"bad.g2o:6:", "wrong kind"});
  ExpectError(kPoses + point + "PARAMS_CAMERACALIB 1 0 0 0 0 0 0 1 0 460 320 240\n",
              {"bad.g2o:6:", "focal lengths must be positive"});
  ExpectError(kPoses + point + "PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1\n",
              {"bad.g2o:6:", "duplicate parameter 0"});
  ExpectError(kPoses + point + "PARAMS_SE3OFFSET 1 0 0 0 0 0 0 3\n",
              {"bad.g2o:6:", "quaternion of parameter 1"});
  ExpectError(std::string(kPoses) + "VERTEX_TRACKXYZ 5 1 2\n",
              {"bad.g2o:5:", "VERTEX_TRACKXYZ expects 4 fields, got 3"});
  ExpectError("VERTEX_SE2 0 0 0 0\nVERTEX_TRACKXYZ 5 1 2 3\nPARAMS_SE3OFFSET 0 0 0 0 0 0 0 1\n"
              "EDGE_SE3_TRACKXYZ 0 5 0 1 2 3 1 0 0 1 0 1\n",
              {"bad.g2o:4:", "mixes SE3 poses into a file of SE2"});
  ExpectError("PARAMS_SE3OFFSET 0 0 0 0 0 0 0 1\nEDGE_SE3_TRACKXYZ 0 5 0 1 2 3 1 0 0 1 0 1\n",
              {"bad.g2o:2:", "need VERTEX lines"});
  // A landmark nobody observes is a vertex without an edge.
  ExpectError(kPoses + point, {"bad.g2o:5:", "vertex 5 has no edge"});
}

TEST(LandmarkStepStreamTest, LandmarksArriveWithTheirFirstObserver) {
  const PoseGraph graph = SmallLandmarkGraph();
  const std::vector<Step> steps = MakeSteps(graph, 2);  // poses {0,1}, {2,3}
  ASSERT_EQ(steps.size(), 2u);
  // Landmarks 10 and 11 are first seen from pose 0, 12 and 13 from pose 1.
  EXPECT_EQ(steps[0].new_landmarks, (std::vector<Key>{10, 11, 12, 13}));
  EXPECT_TRUE(steps[1].new_landmarks.empty());
  int edges = 0;
  for (const Step& step : steps) {
    for (const Edge& edge : step.edges) {
      ++edges;
      const bool from_here = std::count(step.new_poses.begin(), step.new_poses.end(),
                                        edge.from) > 0;
      const bool to_here =
          std::count(step.new_poses.begin(), step.new_poses.end(), edge.to) > 0 ||
          std::count(step.new_landmarks.begin(), step.new_landmarks.end(), edge.to) > 0;
      EXPECT_TRUE(from_here || to_here) << edge.from << "->" << edge.to;
    }
  }
  EXPECT_EQ(edges, static_cast<int>(graph.edges.size()));
  // Prefix of 2 poses: the landmarks they see, and the edges among them.
  const PoseGraph prefix = graph.Prefix(2);
  EXPECT_EQ(prefix.NumPoses(), 2);
  EXPECT_EQ(prefix.NumLandmarks(), 4);
}

TEST(LandmarkStepStreamTest, InitialGuessOfALandmarkComesFromItsObservation) {
  PoseGraph graph = SmallLandmarkGraph();
  const PoseGraph truth = graph;
  // Spoil the file values: the guesses must not use them for point observations.
  for (auto& [key, vertex] : graph.vertices) {
    if (vertex.type == kXyz) vertex.value += Eigen::Vector3d(5, 5, 5);
  }
  const std::vector<Step> steps = MakeSteps(graph, 4);
  const auto guesses = InitialGuesses(steps[0], kSe3, [](Key) -> const Eigen::VectorXd* {
    return nullptr;
  });
  // Pose 0 keeps its file value (the identity), the rest compose exact odometry.
  for (Key key = 0; key < 4; ++key) {
    EXPECT_LT((guesses.at(key) - truth.vertices.at(key).value).norm(), 1e-12) << key;
  }
  for (Key key = 10; key < 13; ++key) {  // point-observed
    EXPECT_LT((guesses.at(key) - truth.vertices.at(key).value).norm(), 1e-12) << key;
  }
  // The pixel-only landmark keeps its file value moved with its observer (same here).
  EXPECT_LT((guesses.at(13) - graph.vertices.at(13).value).norm(), 1e-12);
}

// The dense reference: H = JᵀJ and b = Jᵀr from central differences of every factor
// in tangent coordinates, then Λ = H_kk − H_ke H_ee⁻¹ H_ek, g = b_k − H_ke H_ee⁻¹ b_e.
void DenseReference(const GraphProblem& problem, const std::vector<Key>& eliminate,
                    const std::vector<Key>& keep, Eigen::MatrixXd* lambda,
                    Eigen::VectorXd* g) {
  std::vector<Key> order = eliminate;
  order.insert(order.end(), keep.begin(), keep.end());
  std::map<Key, int> offset;
  int n = 0;
  for (const Key key : order) {
    offset[key] = n;
    n += TangentSize(problem.Type(key));
  }
  Eigen::MatrixXd h = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
  const double step = 1e-6;
  for (const FactorId id : problem.FactorIds()) {
    const std::vector<Key>& keys = problem.FactorKeys(id);
    const ceres::CostFunction& cost = *problem.CostFunction(id);
    std::vector<Eigen::VectorXd> values;
    for (const Key key : keys) values.push_back(problem.Value(key));
    auto residual = [&](const std::vector<Eigen::VectorXd>& x) {
      std::vector<const double*> p;
      for (const auto& v : x) p.push_back(v.data());
      Eigen::VectorXd r(cost.num_residuals());
      EXPECT_TRUE(cost.Evaluate(p.data(), r.data(), nullptr));
      return r;
    };
    const Eigen::VectorXd r0 = residual(values);
    Eigen::MatrixXd j = Eigen::MatrixXd::Zero(r0.size(), n);
    for (size_t k = 0; k < keys.size(); ++k) {
      if (offset.count(keys[k]) == 0) continue;
      const VariableType type = problem.Type(keys[k]);
      for (int i = 0; i < TangentSize(type); ++i) {
        Eigen::VectorXd d = Eigen::VectorXd::Zero(TangentSize(type));
        std::vector<Eigen::VectorXd> xp = values, xm = values;
        d[i] = step;
        ManifoldPlus(type, values[k].data(), d.data(), xp[k].data());
        d[i] = -step;
        ManifoldPlus(type, values[k].data(), d.data(), xm[k].data());
        j.col(offset[keys[k]] + i) = (residual(xp) - residual(xm)) / (2 * step);
      }
    }
    h += j.transpose() * j;
    b += j.transpose() * r0;
  }
  int ne = 0;
  for (const Key key : eliminate) ne += TangentSize(problem.Type(key));
  const int nk = n - ne;
  const Eigen::MatrixXd hee_inv = h.topLeftCorner(ne, ne).inverse();
  *lambda = h.bottomRightCorner(nk, nk) -
            h.bottomLeftCorner(nk, ne) * hee_inv * h.topRightCorner(ne, nk);
  *g = b.tail(nk) - h.bottomLeftCorner(nk, ne) * hee_inv * b.head(ne);
}

TEST(LandmarkMarginalTest, SparseMarginalWithLandmarksInTheBoundaryMatchesDenseReference) {
  PoseGraph graph = SmallLandmarkGraph();
  // Move away from the measurements so that the gradient is not zero.
  std::mt19937 rng(12);
  std::normal_distribution<double> noise(0.0, 0.05);
  GraphProblem problem;
  for (const auto& [key, vertex] : graph.vertices) {
    Eigen::VectorXd value = vertex.value;
    Eigen::VectorXd delta(TangentSize(vertex.type));
    for (int i = 0; i < delta.size(); ++i) delta[i] = noise(rng);
    Eigen::VectorXd moved(value.size());
    ManifoldPlus(vertex.type, value.data(), delta.data(), moved.data());
    problem.AddVariable(key, vertex.type, moved);
  }
  for (const Edge& edge : graph.edges) problem.AddEdge(edge);
  // Eliminate poses 0, 1 and landmark 10; keep pose 2, 3 and landmarks 11, 12, 13
  // (landmarks 11 and 12 are seen from the eliminated poses: in the boundary).
  const std::vector<Key> eliminate = {0, 1, 10};
  const std::vector<Key> keep = {2, 3, 11, 12, 13};
  problem.SetConstant(0, false);
  // Pose 0 needs a prior for H_ee to be definite: a pose prior.
  Eigen::MatrixXd prior_information = Eigen::MatrixXd::Identity(6, 6) * 100.0;
  problem.AddFactor(MakePosePriorCost(kSe3, graph.vertices.at(0).value, prior_information),
                    {0});
  LinearizedMarginal sparse;
  const Status status =
      MarginalizeSparse(problem, problem.FactorIds(), eliminate, keep, &sparse);
  ASSERT_TRUE(status.ok()) << status.message();
  Eigen::MatrixXd lambda;
  Eigen::VectorXd g;
  DenseReference(problem, eliminate, keep, &lambda, &g);
  ASSERT_EQ(sparse.keys, keep);
  ASSERT_EQ(sparse.information.rows(), lambda.rows());
  const double scale = lambda.cwiseAbs().maxCoeff();
  EXPECT_LT((sparse.information - lambda).cwiseAbs().maxCoeff(), 1e-6 * scale);
  EXPECT_LT((sparse.gradient - g).cwiseAbs().maxCoeff(), 1e-6 * (1.0 + g.cwiseAbs().maxCoeff()));
  EXPECT_GT(g.norm(), 1e-3);  // the gradient test is not vacuous
  // The landmarks in the boundary are coupled to the kept poses.
  EXPECT_GT(sparse.information.block(12, 0, 3, 6).norm(), 1.0);
}

// A pose seen by the history through one landmark observation only is free in three
// directions: the covariance route damps it instead of failing, and the observation,
// absorbed by that pose's freedom, tells nothing about the landmark.
TEST(LandmarkMarginalTest, PartlyFreeEliminatedPoseIsDampedNotFatal) {
  std::mt19937 rng(13);
  GraphProblem with, without;
  const Eigen::VectorXd p0 = RandomPose(kSe3, &rng);
  const Eigen::VectorXd p1 = RandomPose(kSe3, &rng);
  const Eigen::VectorXd point = RandomPoint(&rng);
  const Eigen::MatrixXd prior = RandomInformation(6, &rng);
  const Eigen::MatrixXd info0 = RandomInformation(3, &rng);
  const Eigen::VectorXd prior_mean = RandomPose(kSe3, &rng);
  const Eigen::VectorXd z0 = RandomPoint(&rng);
  for (GraphProblem* problem : {&with, &without}) {
    problem->AddVariable(0, kSe3, p0);
    problem->AddVariable(1, kSe3, p1);
    problem->AddVariable(10, kXyz, point);
    problem->AddFactor(MakePosePriorCost(kSe3, prior_mean, prior), {0});
    Edge e;
    e.type = kSe3;
    e.kind = EdgeKind::kPosePoint;
    e.from = 0;
    e.to = 10;
    e.measurement = z0;
    e.information = info0;
    problem->AddEdge(e);
  }
  Edge lone;
  lone.type = kSe3;
  lone.kind = EdgeKind::kPosePoint;
  lone.from = 1;
  lone.to = 10;
  lone.measurement = RandomPoint(&rng);
  lone.information = RandomInformation(3, &rng);
  with.AddEdge(lone);
  LinearizedMarginal damped, reference;
  const Status status =
      MarginalizeThroughCovariance(with, with.FactorIds(), {0, 1}, {10}, &damped);
  ASSERT_TRUE(status.ok()) << status.message();
  // The reference: pose 1 and its observation are not there at all.
  ASSERT_TRUE(MarginalizeDense(without, without.FactorIds(), {0}, {10}, &reference).ok());
  const double scale = reference.information.cwiseAbs().maxCoeff();
  EXPECT_LT((damped.information - reference.information).cwiseAbs().maxCoeff(), 1e-5 * scale);
}

}  // namespace
}  // namespace csslam
