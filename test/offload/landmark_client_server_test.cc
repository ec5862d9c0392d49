// Landmarks through the whole client-server pipeline on a small world: a walker
// circling a room twice, observing wall landmarks in 3D. With zero lag and zero server
// time the temporal device reproduces the batch optimum (the marginal covers the
// landmarks in the boundary); sparsified and loop-closure configurations run clean;
// the fixed-lag device's memory follows the window.

#include <cmath>
#include <random>
#include <string>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/experiment.h"

namespace csslam {
namespace {

constexpr VariableType kSe3 = VariableType::kPose3;

Eigen::VectorXd Pose(const Eigen::Vector3d& t, double yaw) {
  Eigen::VectorXd p(7);
  const Eigen::Quaterniond q(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  p << t, q.x(), q.y(), q.z(), q.w();
  return p;
}

Eigen::VectorXd Perturb(const Eigen::VectorXd& pose, std::mt19937* rng, double sigma_t,
                        double sigma_r) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::VectorXd delta(7);
  const Eigen::Vector3d w(sigma_r * n(*rng), sigma_r * n(*rng), sigma_r * n(*rng));
  const Eigen::Quaterniond dq(Eigen::AngleAxisd(w.norm(), w.normalized()));
  delta << sigma_t * n(*rng), sigma_t * n(*rng), sigma_t * n(*rng), dq.x(), dq.y(), dq.z(),
      dq.w();
  return ComposePoses(kSe3, pose, delta);
}

// 2 laps of an 8 m x 6 m rectangle (keyframes every ~0.35 m) inside a 12 m x 10 m room
// with landmarks on its walls; each keyframe sees up to 12 landmarks ahead within 5 m.
PoseGraph SmallWorld(int num_poses) {
  std::mt19937 rng(21);
  std::vector<Eigen::VectorXd> truth;
  const double perimeter = 28.0;
  for (int i = 0; i < num_poses; ++i) {
    const double s = std::fmod(0.35 * i, perimeter);
    Eigen::Vector3d t;
    double yaw;
    if (s < 8) { t = {s - 4, -3, 1.6}; yaw = 0; }
    else if (s < 14) { t = {4, s - 8 - 3, 1.6}; yaw = M_PI / 2; }
    else if (s < 22) { t = {4 - (s - 14), 3, 1.6}; yaw = M_PI; }
    else { t = {-4, 3 - (s - 22), 1.6}; yaw = -M_PI / 2; }
    truth.push_back(Pose(t, yaw));
  }
  std::vector<Eigen::Vector3d> landmarks;
  for (double z : {0.8, 1.6, 2.4}) {
    for (double x = -5.5; x <= 5.5; x += 1.0) {
      landmarks.emplace_back(x, -5, z);
      landmarks.emplace_back(x, 5, z);
    }
    for (double y = -4.5; y <= 4.5; y += 1.0) {
      landmarks.emplace_back(-6, y, z);
      landmarks.emplace_back(6, y, z);
    }
  }
  PoseGraph graph;
  std::normal_distribution<double> n(0.0, 1.0);
  auto add = [&](Edge edge) {
    edge.id = static_cast<std::int64_t>(graph.edges.size());
    edge.type = kSe3;
    graph.edges.push_back(std::move(edge));
  };
  Eigen::VectorXd noisy = truth[0];
  graph.vertices[0] = Vertex{kSe3, noisy};
  const int first_landmark = 1000;
  std::map<int, int> seen;
  for (int i = 0; i < num_poses; ++i) {
    if (i > 0) {
      Edge odometry;
      odometry.from = i - 1;
      odometry.to = i;
      odometry.measurement =
          Perturb(BetweenPoses(kSe3, truth[i - 1], truth[i]), &rng, 0.01, 0.005);
      odometry.information = Eigen::MatrixXd::Identity(6, 6);
      odometry.information.topLeftCorner(3, 3) *= 1e4;
      odometry.information.bottomRightCorner(3, 3) *= 4e4;
      add(odometry);
      noisy = ComposePoses(kSe3, noisy, odometry.measurement);
      graph.vertices[i] = Vertex{kSe3, noisy};
    }
    const Eigen::Quaterniond q(truth[i][6], truth[i][3], truth[i][4], truth[i][5]);
    int observed = 0;
    for (int l = 0; l < static_cast<int>(landmarks.size()) && observed < 12; ++l) {
      const Eigen::Vector3d in_body = q.conjugate() * (landmarks[l] - truth[i].head<3>());
      if (in_body.x() < 0.5 || in_body.norm() > 5.0) continue;
      Edge observation;
      observation.kind = EdgeKind::kPosePoint;
      observation.from = i;
      observation.to = first_landmark + l;
      observation.measurement =
          in_body + 0.02 * Eigen::Vector3d(n(rng), n(rng), n(rng));
      observation.information = Eigen::MatrixXd::Identity(3, 3) * 2500.0;
      add(observation);
      if (seen[l]++ == 0) {
        graph.vertices[first_landmark + l] =
            Vertex{VariableType::kPoint3,
                   PointFromObservation(noisy, Eigen::VectorXd(), observation.measurement)};
      }
      ++observed;
    }
  }
  return graph;
}

class LandmarkClientServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    graph_ = SmallWorld(160);
    steps_ = MakeSteps(graph_, 10);
    ASSERT_TRUE(ComputePseudoGroundTruth(graph_, PseudoGroundTruthOptions(), &truth_).ok());
  }

  static RunMetrics Run(const std::string& name, double lag, int separator_size = 30) {
    Configuration configuration;
    EXPECT_TRUE(ParseConfiguration(name, &configuration).ok());
    ExperimentOptions options;
    options.separator_size = separator_size;
    options.device.iterations_per_step = 50;
    options.server.max_iterations = 200;
    options.server.function_tolerance = 1e-15;
    options.simulation.step_period_s = 0.3;  // the paper's visual-inertial setting
    options.simulation.comm_lag_s = lag;
    options.simulation.fixed_server_time = true;
    options.simulation.server_time_s = lag;
    RunMetrics metrics;
    SimulationResult result;
    EXPECT_TRUE(
        RunExperiment(kSe3, steps_, truth_, configuration, options, {}, &metrics, &result)
            .ok());
    return metrics;
  }

  static PoseGraph graph_;
  static std::vector<Step> steps_;
  static PseudoGroundTruth truth_;
};

PoseGraph LandmarkClientServerTest::graph_;
std::vector<Step> LandmarkClientServerTest::steps_;
PseudoGroundTruth LandmarkClientServerTest::truth_;

TEST_F(LandmarkClientServerTest, TheWorldHasLandmarksAndRevisits) {
  EXPECT_EQ(graph_.NumPoses(), 160);
  EXPECT_GT(graph_.NumLandmarks(), 50);
  int steps_with_landmarks = 0;
  for (const Step& step : steps_) steps_with_landmarks += !step.new_landmarks.empty();
  EXPECT_GE(steps_with_landmarks, 4);
  // The second lap brings no new landmark: everything is re-observed.
  EXPECT_TRUE(steps_.back().new_landmarks.empty());
}

TEST_F(LandmarkClientServerTest, TemporalWithZeroLagReproducesThePseudoGroundTruth) {
  const RunMetrics m = Run("temporal", 0.0);
  EXPECT_EQ(m.steps_answered, 16);
  EXPECT_EQ(m.summaries_rejected, 0);
  EXPECT_GT(m.summaries_applied, 10);
  EXPECT_LT(m.translation_error_m.mean, 1e-4);
  EXPECT_LT(m.rotation_error_rad.max, 1e-4);
}

TEST_F(LandmarkClientServerTest, EveryConfigurationRunsCleanWithDelay) {
  const RunMetrics fixed_lag = Run("fixed-lag", 0.1);
  for (const std::string name :
       {"baseline", "temporal", "temporal+s", "temporal+s:clt", "temporal+lc", "temporal+s+lc", "spatial",
        "spatial+s+lc"}) {
    SCOPED_TRACE(name);
    const RunMetrics m = Run(name, 0.1);
    EXPECT_EQ(m.steps_answered, 16);
    EXPECT_GT(m.summaries_applied, 5);
    EXPECT_TRUE(std::isfinite(m.translation_error_m.mean));
    if (name.rfind("temporal", 0) == 0) {
      EXPECT_EQ(m.summaries_rejected, 0);
      // The server's summaries help: better than the device alone.
      EXPECT_LT(m.translation_error_m.mean, fixed_lag.translation_error_m.mean);
    }
    if (name.find("+lc") != std::string::npos) {
      EXPECT_GT(m.packages_applied, 0);
    }
    if (name.find("+s") != std::string::npos) {
      EXPECT_LT(m.message_floats_max, Run("temporal", 0.1).message_floats_max);
    }
  }
}

TEST_F(LandmarkClientServerTest, FixedLagMemoryFollowsTheWindowNotTheTrajectory) {
  const RunMetrics short_window = Run("fixed-lag", 0.0, 20);
  // 20 poses and the landmarks they see (12 per pose at most): bounded.
  EXPECT_LE(short_window.device_variables.max, 20 + 10 + 20 * 12);
}

}  // namespace
}  // namespace csslam
