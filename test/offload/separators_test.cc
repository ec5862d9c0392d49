// Landmark separators on a small generated VIO world (issue 21, part 3): a summary
// carries the value of a landmark separator only where the marginal needs it (a
// historic factor touches the landmark) or the device lacks it (a reload); the device
// re-triangulates the others from the observations it holds. The separators themselves
// are unchanged (the W poses and every landmark they observe), so the accounting stays
// exact (after every summary each edge up to the summary's step is either held by the
// device or counted in the summary's history, once), and with zero lag the device
// still reproduces the pseudo ground truth.

#include <algorithm>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/vio_generator.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/device.h"
#include "offload/experiment.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kSeparators = 40;  // W

// 300 keyframes through a floor of 2 x 2 rooms (revisits), 20 observations each.
PoseGraph SmallVioWorld() {
  VioOptions options;
  options.seed = 7;
  options.num_keyframes = 300;
  options.floor_size_x = 16.0;
  options.floor_size_y = 16.0;
  options.rooms_x = 2;
  options.rooms_y = 2;
  options.max_observations_per_keyframe = 20;
  PoseGraph graph;
  const Status status = GenerateVio(options, &graph);
  EXPECT_TRUE(status.ok()) << status.message();
  return graph;
}

class SeparatorsTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    graph_ = SmallVioWorld();
    steps_ = MakeSteps(graph_, 10);
    for (const Step& step : steps_) {
      for (const Key key : step.new_poses) pose_step_[key] = step.index;
      for (const Key key : step.new_landmarks) landmark_step_[key] = step.index;
      for (const Edge& edge : step.edges) edges_[edge.id] = edge;
    }
  }

  static Configuration Parse(const std::string& name) {
    Configuration configuration;
    EXPECT_TRUE(ParseConfiguration(name, &configuration).ok()) << name;
    return configuration;
  }

  // The server and device of `config` at kSeparators, as the runtime builds them; false
  // (with a test failure) when the configuration does not apply.
  struct ServerAndDevice {
    std::unique_ptr<Server> server;
    std::unique_ptr<Device> device;
  };
  static bool Make(const std::string& config, ServerAndDevice* made) {
    DeviceOptions device_options;
    ServerOptions server_options;
    const Status status =
        ApplyConfiguration(Parse(config), kSeparators, &device_options, &server_options);
    EXPECT_TRUE(status.ok()) << config << ": " << status.message();
    if (!status.ok()) return false;
    made->server = std::make_unique<Server>(VariableType::kPose3, server_options);
    made->device = std::make_unique<Device>(VariableType::kPose3, device_options);
    return true;
  }

  static PoseGraph graph_;
  static std::vector<Step> steps_;
  static std::map<Key, int> pose_step_;      // the step each variable arrived in
  static std::map<Key, int> landmark_step_;
  static std::map<std::int64_t, Edge> edges_;
};

PoseGraph SeparatorsTest::graph_;
std::vector<Step> SeparatorsTest::steps_;
std::map<Key, int> SeparatorsTest::pose_step_;
std::map<Key, int> SeparatorsTest::landmark_step_;
std::map<std::int64_t, Edge> SeparatorsTest::edges_;

// A device and a server on a step clock: the server runs a cycle after every step; its
// summary reaches the device `lag` steps later, before that step's solve.
// `on_summary(summary, server_edges, device)` runs after each application, with every
// edge the server had integrated when it formed the summary.
template <typename OnSummary>
void RunLagged(const std::vector<Step>& steps, int lag, Server* server, Device* device,
               OnSummary on_summary) {
  struct InFlight {
    SummaryMessage summary;
    int apply_at = 0;
    std::vector<std::int64_t> server_edges;
  };
  std::deque<InFlight> in_flight;
  std::vector<std::int64_t> received;
  for (const Step& step : steps) {
    server->Receive(device->AddStep(step));
    for (const Edge& edge : step.edges) received.push_back(edge.id);
    std::optional<SummaryMessage> summary = server->RunCycle();
    if (summary.has_value()) {
      in_flight.push_back({std::move(*summary), step.index + lag, received});
    }
    while (!in_flight.empty() && in_flight.front().apply_at <= step.index) {
      EXPECT_TRUE(device->ApplySummary(in_flight.front().summary).applied)
          << "summary of step " << in_flight.front().summary.server_step;
      on_summary(in_flight.front().summary, in_flight.front().server_edges, *device);
      in_flight.pop_front();
    }
    device->Solve(step);
  }
}

// Spatial separators: the W poses nearest to the latest one (by the server's estimate,
// computed here independently) and the poses that arrived since the previous summary
// (at most W, the newest), the device's chain that the steps in flight connect to;
// temporal ones stay the W newest.
TEST_F(SeparatorsTest, SpatialSummariesKeepThePosesSinceThePreviousSummary) {
  for (const std::string config : {"temporal", "spatial"}) {
    SCOPED_TRACE(config);
    ServerAndDevice made;
    ASSERT_TRUE(Make(config, &made));
    Server& server = *made.server;
    Device& device = *made.device;
    std::vector<Key> poses;  // in arrival order
    int previous_summary_step = -1;
    for (const Step& step : steps_) {
      if (step.index > 20) break;
      server.Receive(device.AddStep(step));
      poses.insert(poses.end(), step.new_poses.begin(), step.new_poses.end());
      // Summaries three and seven steps apart: 30 and 70 poses since the previous one.
      if (step.index != 6 && step.index != 9 && step.index != 16 && step.index != 19) continue;
      const std::optional<SummaryMessage> summary = server.RunCycle();
      ASSERT_TRUE(summary.has_value());
      const std::set<Key> chosen(summary->separators.begin(), summary->separators.end());
      std::set<Key> expected;
      if (config == "temporal") {
        expected.insert(poses.end() - kSeparators, poses.end());
      } else {
        const GraphProblem& problem = server.problem();
        const Eigen::Vector3d latest = problem.Value(poses.back()).head<3>();
        std::vector<std::pair<double, Key>> by_distance;
        for (size_t i = 0; i < poses.size(); ++i) {
          by_distance.emplace_back(
              (problem.Value(poses[i]).head<3>() - latest).squaredNorm(), poses[i]);
        }
        std::sort(by_distance.begin(), by_distance.end());
        for (int i = 0; i < kSeparators; ++i) expected.insert(by_distance[i].second);
        // ... at most W of them, the newest (W = 40).
        int since = 0;
        for (const Key key : poses) since += pose_step_.at(key) > previous_summary_step;
        EXPECT_EQ(since, step.index == 9 || step.index == 19 ? 30 : 70);
        expected.insert(poses.end() - std::min(since, kSeparators), poses.end());
      }
      std::set<Key> chosen_poses;
      for (const Key key : chosen) {
        if (pose_step_.count(key) > 0) chosen_poses.insert(key);
      }
      EXPECT_EQ(chosen_poses, expected) << "summary of step " << step.index;
      previous_summary_step = step.index;
    }
  }
}

TEST_F(SeparatorsTest, TheWorldHasLandmarksSeenAgainLater) {
  EXPECT_EQ(graph_.NumPoses(), 300);
  EXPECT_GT(graph_.NumLandmarks(), 300);
  // Some landmark is observed by keyframes more than W apart (the rooms are revisited).
  std::map<Key, std::pair<Key, Key>> span;  // landmark -> first, last observer
  for (const auto& [id, edge] : edges_) {
    if (edge.kind != EdgeKind::kPosePoint) continue;
    auto [it, inserted] = span.try_emplace(edge.to, edge.from, edge.from);
    it->second.first = std::min(it->second.first, edge.from);
    it->second.second = std::max(it->second.second, edge.from);
  }
  int revisited = 0;
  for (const auto& [landmark, observers] : span) {
    revisited += observers.second - observers.first > kSeparators;
  }
  EXPECT_GT(revisited, 20);
}

// Every pose separator and every landmark separator a historic factor touches (the
// boundary B) or the device does not hold (reloaded) carries its value; every other
// landmark separator (its observers all separators) carries none. Separators are the W
// poses and every landmark they observe.
TEST_F(SeparatorsTest, LandmarkValuesTravelOnlyWhereTheMarginalNeedsThem) {
  for (const std::string config : {"temporal", "spatial"}) {
    SCOPED_TRACE(config);
    ServerAndDevice made;
    ASSERT_TRUE(Make(config, &made));
    Server& server = *made.server;
    Device& device = *made.device;
    int summaries = 0, with_value = 0, without_value = 0;
    RunLagged(
        steps_, 3, &server, &device,
        [&](const SummaryMessage& summary, const std::vector<std::int64_t>& server_edges,
            const Device&) {
          ++summaries;
          const std::set<Key> separators(summary.separators.begin(),
                                         summary.separators.end());
          const std::set<Key> reloaded(summary.reloaded.begin(), summary.reloaded.end());
          std::set<Key> observed, touched_by_history;
          for (const std::int64_t id : server_edges) {
            const Edge& edge = edges_.at(id);
            if (edge.kind != EdgeKind::kPosePoint) continue;
            if (separators.count(edge.from) > 0) observed.insert(edge.to);
            if (separators.count(edge.from) == 0) touched_by_history.insert(edge.to);
          }
          std::set<Key> landmarks;
          for (size_t i = 0; i < summary.separators.size(); ++i) {
            const Key key = summary.separators[i];
            const bool has_value = summary.separator_values[i].size() > 0;
            if (pose_step_.count(key) > 0) {
              EXPECT_TRUE(has_value) << "pose " << key;
              continue;
            }
            landmarks.insert(key);
            const bool needs_value =
                touched_by_history.count(key) > 0 || reloaded.count(key) > 0;
            EXPECT_EQ(has_value, needs_value)
                << "landmark " << key << " in the summary of step " << summary.server_step;
            ++(has_value ? with_value : without_value);
          }
          EXPECT_EQ(landmarks, observed) << "summary of step " << summary.server_step;
        });
    EXPECT_GT(summaries, 20);
    // Both kinds occur (the small world's landmarks are mostly seen across W).
    EXPECT_GT(with_value, 100);
    EXPECT_GT(without_value, 100);
  }
}

// With zero lag the device's re-triangulation of a landmark without a value gives the
// server's estimate (the poses it is solved against are the server's, the observations
// the same).
TEST_F(SeparatorsTest, RetriangulatedLandmarksMatchTheServerWithZeroLag) {
  DeviceOptions device_options;
  ServerOptions server_options;
  ASSERT_TRUE(ApplyConfiguration(Parse("temporal"), kSeparators, &device_options,
                                 &server_options)
                  .ok());
  server_options.max_iterations = 200;
  server_options.function_tolerance = 1e-15;
  Server server(VariableType::kPose3, server_options);
  Device device(VariableType::kPose3, device_options);
  int compared = 0;
  double largest = 0.0;
  RunLagged(steps_, 0, &server, &device,
            [&](const SummaryMessage& summary, const std::vector<std::int64_t>&,
                const Device& held) {
              for (size_t i = 0; i < summary.separators.size(); ++i) {
                if (summary.separator_values[i].size() > 0) continue;
                const Key key = summary.separators[i];
                largest = std::max(largest, (held.problem().Value(key) -
                                             server.problem().Value(key)).norm());
                ++compared;
              }
            });
  EXPECT_GT(compared, 1000);
  EXPECT_LT(largest, 1e-6);
}

// After every summary (three steps late), every edge the server had is either held by
// the device (both ends separators: the server leaves it out of the marginal) or in the
// summary's history Zh (an end is not a separator: a historic landmark or pose), never
// both; and the device holds no landmark the summary left to the history (not a
// separator, arrived before the summary).
TEST_F(SeparatorsTest, EveryObservationIsCountedExactlyOnceAfterEverySummary) {
  for (const std::string config : {"temporal", "temporal+s", "spatial"}) {
    SCOPED_TRACE(config);
    ServerAndDevice made;
    ASSERT_TRUE(Make(config, &made));
    Server& server = *made.server;
    Device& device = *made.device;
    int summaries = 0, historic_observations = 0, held_observations = 0;
    RunLagged(steps_, 3, &server, &device,
              [&](const SummaryMessage& summary,
                  const std::vector<std::int64_t>& server_edges, const Device& held) {
                ++summaries;
                const std::set<Key> separators(summary.separators.begin(),
                                               summary.separators.end());
                const std::vector<std::int64_t> ids = held.HeldEdgeIds();
                const std::set<std::int64_t> on_device(ids.begin(), ids.end());
                for (const std::int64_t id : server_edges) {
                  const Edge& edge = edges_.at(id);
                  const bool in_history =
                      separators.count(edge.from) == 0 || separators.count(edge.to) == 0;
                  const bool held_edge = on_device.count(id) > 0;
                  EXPECT_NE(in_history, held_edge)
                      << "edge " << edge.from << "->" << edge.to
                      << " after the summary of step " << summary.server_step
                      << (held_edge ? ": counted twice" : ": missing");
                  if (edge.kind == EdgeKind::kPosePoint) {
                    ++(in_history ? historic_observations : held_observations);
                  }
                }
                for (const Key key : held.problem().Keys()) {
                  if (held.problem().Type(key) != VariableType::kPoint3) continue;
                  // A landmark newer than the summary is the device's own.
                  const bool newer = landmark_step_.at(key) > summary.server_step;
                  EXPECT_TRUE(separators.count(key) > 0 || newer)
                      << "landmark " << key << " left to the history of step "
                      << summary.server_step << " is still on the device";
                }
              });
    EXPECT_GT(summaries, 20);
    EXPECT_GT(historic_observations, 0);
    EXPECT_GT(held_observations, 0);
  }
}

// Zero lag and zero server time: the device answers at the server's optimum, the
// landmarks without values included, dense and sparsified.
TEST_F(SeparatorsTest, WithZeroLagTheDeviceReproducesThePseudoGroundTruth) {
  PseudoGroundTruth truth;
  ASSERT_TRUE(ComputePseudoGroundTruth(graph_, PseudoGroundTruthOptions(), &truth).ok());
  for (const std::string config : {"temporal", "temporal+s"}) {
    SCOPED_TRACE(config);
    ExperimentOptions options;
    options.separator_size = kSeparators;
    options.device.iterations_per_step = 50;
    options.server.max_iterations = 200;
    options.server.function_tolerance = 1e-15;
    options.simulation.step_period_s = 0.3;
    options.simulation.comm_lag_s = 0.0;
    options.simulation.fixed_server_time = true;
    options.simulation.server_time_s = 0.0;
    RunMetrics metrics;
    SimulationResult result;
    ASSERT_TRUE(RunExperiment(VariableType::kPose3, steps_, truth, Parse(config), options,
                              {}, &metrics, &result)
                    .ok());
    EXPECT_EQ(metrics.summaries_rejected, 0);
    EXPECT_GT(metrics.summaries_applied, 20);
    EXPECT_LT(metrics.translation_error_m.max, 1e-4);
    EXPECT_LT(metrics.rotation_error_rad.max, 1e-4);
  }
}

}  // namespace
}  // namespace csslam
