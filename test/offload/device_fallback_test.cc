// The summary's region of validity (DeviceOptions::summary_validity_rotation_rad,
// Device::FallBackIfOutsideSummary), on parking-garage's loop closure of steps 98-103
// with a five-step summary delay, temporal W = 100: there the live solve rotates the
// summary's separators up to 0.017 rad from the summary's point, and the device must
// answer those steps as the baseline would (separators held at the summary's values).

#include <algorithm>
#include <deque>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "estimator/graph_problem.h"
#include "offload/configuration.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kSteps = 115;  // past the loop closure and the summaries that cover it
constexpr int kLag = 5;      // steps between a server cycle and its summary's arrival
constexpr double kBound = 0.005;

struct GarageRun {
  int answers = 0;
  int fallbacks = 0;
  int outside = 0;                // answers whose live solve left the region
  double largest_rotation = 0.0;  // of a summary separator from its x̄, in a live solve
  double largest_fallback_gap = 0.0;  // fallback answer against the reference solve
  std::vector<std::map<Key, Eigen::VectorXd>> answers_by_step;
};

// The fixed-separator problem solved independently: the edges the device holds, the
// summary's separators constant at the values it sent, the first pose the gauge,
// started from the device's values and solved to convergence.
double GapToFixedSeparatorSolve(const PoseGraph& graph,
                                const std::map<std::int64_t, Edge>& edges,
                                const SummaryMessage& summary, const Device& device,
                                const StepAnswer& answer) {
  GraphProblem reference;
  for (const std::int64_t id : device.HeldEdgeIds()) {
    const Edge& edge = edges.at(id);
    for (const Key key : {edge.from, edge.to}) {
      if (!reference.HasVariable(key)) {
        reference.AddVariable(key, VariableType::kPose3, device.problem().Value(key));
      }
    }
    reference.AddEdge(edge);
  }
  for (size_t i = 0; i < summary.separators.size(); ++i) {
    const Key key = summary.separators[i];
    if (!reference.HasVariable(key)) continue;
    reference.SetValue(key, summary.separator_values[i]);
    reference.SetConstant(key, true);
  }
  const Key gauge = graph.vertices.begin()->first;
  if (reference.HasVariable(gauge)) reference.SetConstant(gauge, true);
  ceres::Solver::Summary solved;
  reference.Solve(SparseSolverOptions(200, 1e-14, 1e-12, 1e-12), &solved);
  double gap = 0.0;
  for (const auto& [key, value] : answer.new_poses) {
    gap = std::max(gap, (Translation(VariableType::kPose3, value) -
                         Translation(VariableType::kPose3, reference.Value(key)))
                            .norm());
  }
  return gap;
}

GarageRun RunGarage(double bound) {
  PoseGraph graph;
  const Status read = ReadG2o(std::string(CSSLAM_DATA_DIR) + "/parking-garage.g2o",
                              G2oReadOptions(), &graph);
  EXPECT_TRUE(read.ok()) << read.message();
  const std::vector<Step> steps = MakeSteps(graph, 10);
  std::map<std::int64_t, Edge> edges;
  for (const Step& step : steps) {
    for (const Edge& edge : step.edges) edges[edge.id] = edge;
  }
  Configuration configuration;
  EXPECT_TRUE(ParseConfiguration("temporal", &configuration).ok());
  DeviceOptions device_options;
  ServerOptions server_options;
  EXPECT_TRUE(
      ApplyConfiguration(configuration, 100, &device_options, &server_options).ok());
  device_options.summary_validity_rotation_rad = bound;
  Device device(VariableType::kPose3, device_options);
  Server server(VariableType::kPose3, server_options);

  GarageRun run;
  std::deque<std::pair<int, SummaryMessage>> in_flight;  // (apply at step, summary)
  std::optional<SummaryMessage> applied;
  for (int k = 0; k < kSteps; ++k) {
    server.Receive(device.AddStep(steps[k]));
    ServerCycleSummary cycle;
    std::optional<SummaryMessage> summary = server.RunCycle(&cycle);
    if (summary.has_value()) in_flight.emplace_back(k + kLag, std::move(*summary));
    while (!in_flight.empty() && in_flight.front().first <= k) {
      EXPECT_TRUE(device.ApplySummary(in_flight.front().second).applied);
      applied = std::move(in_flight.front().second);
      in_flight.pop_front();
    }
    const StepAnswer answer = device.Solve(steps[k]);
    ++run.answers;
    run.answers_by_step.push_back(answer.new_poses);
    if (!applied.has_value()) continue;
    run.largest_rotation = std::max(run.largest_rotation, answer.summary_rotation_rad);
    if (answer.summary_rotation_rad > kBound) ++run.outside;
    if (answer.fell_back) {
      EXPECT_GT(answer.summary_rotation_rad, kBound) << "step " << k;
    }
    if (answer.fell_back) {
      ++run.fallbacks;
      run.largest_fallback_gap =
          std::max(run.largest_fallback_gap,
                   GapToFixedSeparatorSolve(graph, edges, *applied, device, answer));
    }
  }
  EXPECT_EQ(run.fallbacks, device.fallbacks());
  return run;
}

TEST(DeviceFallbackTest, TheBoundIsOffByDefaultAndValidated) {
  DeviceOptions options;
  EXPECT_EQ(options.summary_validity_rotation_rad, 0.0);
  std::string error;
  options.summary_validity_rotation_rad = 0.02;
  EXPECT_TRUE(options.IsValid(&error));
  for (const double bad : {-0.1, std::numeric_limits<double>::infinity(),
                           std::numeric_limits<double>::quiet_NaN()}) {
    options.summary_validity_rotation_rad = bad;
    EXPECT_FALSE(options.IsValid(&error)) << bad;
    EXPECT_NE(error.find("summary_validity_rotation_rad"), std::string::npos);
  }
}

// Without the bound the live solve leaves the region around the loop closure; with it no
// answer's live solve that leaves it is kept: each is answered with the fixed-separator
// problem's optimum.
TEST(DeviceFallbackTest, AnswersOutsideTheSummarysRegionAreTheBaselines) {
  // A bound no rotation reaches: the check runs and reports, and never falls back.
  const GarageRun off = RunGarage(3.0);
  const GarageRun on = RunGarage(kBound);
  ASSERT_EQ(off.answers, kSteps);
  ASSERT_EQ(on.answers, kSteps);
  EXPECT_EQ(off.fallbacks, 0);
  EXPECT_GT(off.largest_rotation, 2 * kBound) << "the case must leave the region";
  EXPECT_GT(off.outside, 0);
  EXPECT_GT(on.fallbacks, 0);
  EXPECT_EQ(on.fallbacks, on.outside);
  EXPECT_LT(on.largest_fallback_gap, 1e-3);
  // Before the first step that leaves the region the two devices are the same.
  int first_difference = -1;
  for (int k = 0; k < kSteps && first_difference < 0; ++k) {
    for (const auto& [key, value] : on.answers_by_step[k]) {
      if ((value - off.answers_by_step[k].at(key)).norm() > 0.0) first_difference = k;
    }
  }
  EXPECT_GT(first_difference, 10);
}

}  // namespace
}  // namespace csslam
