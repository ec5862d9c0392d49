// The device against independent references, on bundled 3D graphs with a real summary
// delay (issue 21):
// - Accounting: after every summary, the device's edges and the summary's history
//   factors (those touching a non-separator) are together every edge up to the
//   summary's step, each exactly once (spatial reloads once lost edges here).
// - Oracle: after every answer, the device's newest poses against O2, the solution of
//   the same information with the history kept as its exact nonlinear factors (every
//   edge the server had at the applied summary, plus the edges the device holds);
//   and a device that solves its own problem to convergence (O1) must not be further
//   from O2 than the real-time one: the device must not walk out of its summary's
//   region of validity into a minimum the exact history does not have.

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <deque>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/graph_problem.h"
#include "offload/configuration.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {
namespace {

PoseGraph LoadBundled(const std::string& name) {
  PoseGraph graph;
  const Status status =
      ReadG2o(std::string(CSSLAM_DATA_DIR) + "/" + name, G2oReadOptions(), &graph);
  EXPECT_TRUE(status.ok()) << status.message();
  return graph;
}

// A bundled graph's step stream (10 poses per step), its edges by id, and the device's
// and server's options for `config` at W = `separators`.
struct Stream {
  PoseGraph graph;
  std::vector<Step> steps;
  std::map<std::int64_t, Edge> edges;
  DeviceOptions device;
  ServerOptions server;
};
Stream LoadStream(const std::string& name, const std::string& config, int separators) {
  Stream stream;
  stream.graph = LoadBundled(name);
  stream.steps = MakeSteps(stream.graph, 10);
  for (const Step& step : stream.steps) {
    for (const Edge& edge : step.edges) stream.edges[edge.id] = edge;
  }
  Configuration configuration;
  EXPECT_TRUE(ParseConfiguration(config, &configuration).ok()) << config;
  EXPECT_TRUE(
      ApplyConfiguration(configuration, separators, &stream.device, &stream.server).ok());
  return stream;
}

// A summary on its way to the device, and what the server held when it formed it.
struct InFlight {
  SummaryMessage summary;
  int apply_at = 0;                   // the device step that first sees it
  std::vector<std::int64_t> server_edges;  // every edge the server had integrated
};

// Device(s) and server on a step clock: the server runs a cycle after every step it
// receives; its summary reaches the devices `lag` steps later, before their solve.
// `on_summary(summary, server_edges, device)` runs after each application,
// `on_answer(step, answers, applied)` after each step's solves (answers per device;
// `applied`: the last summary applied, or null).
template <typename OnSummary, typename OnAnswer>
void RunLagged(const std::vector<Step>& steps, int num_steps, int lag, Server* server,
               const std::vector<Device*>& devices, OnSummary on_summary,
               OnAnswer on_answer) {
  std::deque<InFlight> in_flight;
  std::vector<std::int64_t> received;
  InFlight applied;
  bool has_applied = false;
  for (int k = 0; k < num_steps && k < static_cast<int>(steps.size()); ++k) {
    StepMessage message;
    for (size_t d = 0; d < devices.size(); ++d) {
      StepMessage m = devices[d]->AddStep(steps[k]);
      if (d == 0) message = std::move(m);
    }
    server->Receive(message);
    for (const Edge& edge : steps[k].edges) received.push_back(edge.id);
    ServerCycleSummary cycle;
    std::optional<SummaryMessage> summary = server->RunCycle(&cycle);
    if (summary.has_value()) in_flight.push_back({std::move(*summary), k + lag, received});
    while (!in_flight.empty() && in_flight.front().apply_at <= k) {
      bool ok = true;
      for (Device* device : devices) {
        ok &= device->ApplySummary(in_flight.front().summary).applied;
      }
      EXPECT_TRUE(ok) << "summary of step " << in_flight.front().summary.server_step;
      on_summary(in_flight.front().summary, in_flight.front().server_edges, *devices[0]);
      applied = std::move(in_flight.front());
      has_applied = true;
      in_flight.pop_front();
    }
    std::vector<StepAnswer> answers;
    for (Device* device : devices) answers.push_back(device->Solve(steps[k]));
    on_answer(steps[k], answers, has_applied ? &applied : nullptr);
  }
}

// The largest distance between the translations of `answer`'s poses and `reference`.
double LargestTranslationGap(const StepAnswer& answer, const GraphProblem& reference) {
  double gap = 0.0;
  for (const auto& [key, value] : answer.new_poses) {
    gap = std::max(gap, (value.head<3>() - reference.Value(key).head<3>()).norm());
  }
  return gap;
}

// After every summary of a spatial sphere2500 run (W = 100, summaries 3 steps late),
// every edge up to the summary's step is held by the device or in the summary's
// history, exactly once. With `max_variables` the device is at its memory bound, and
// summaries name separators it marginalized after the report they were built on.
struct Accounting {
  int summaries = 0, reloads = 0, taken_back = 0;
};
Accounting CheckEdgeAccounting(int max_variables, int lag = 3) {
  Stream stream = LoadStream("sphere2500.g2o", "spatial", 100);
  stream.device.max_variables = max_variables;
  const std::map<std::int64_t, Edge>& edges = stream.edges;
  Device device(VariableType::kPose3, stream.device);
  Server server(VariableType::kPose3, stream.server);
  Accounting accounting;
  int& summaries = accounting.summaries;
  int& reloads = accounting.reloads;
  RunLagged(
      stream.steps, 60, lag, &server, {&device},
      [&](const SummaryMessage& summary, const std::vector<std::int64_t>& server_edges,
          const Device& held) {
        ++summaries;
        reloads += static_cast<int>(summary.reloaded.size());
        const std::set<Key> separators(summary.separators.begin(), summary.separators.end());
        const std::vector<std::int64_t> ids = held.HeldEdgeIds();
        const std::set<std::int64_t> on_device(ids.begin(), ids.end());
        for (const std::int64_t id : server_edges) {
          const Edge& edge = edges.at(id);
          const bool in_history =
              separators.count(edge.from) == 0 || separators.count(edge.to) == 0;
          const bool held_edge = on_device.count(id) > 0;
          EXPECT_NE(in_history, held_edge)
              << "edge " << edge.from << "->" << edge.to << " after the summary of step "
              << summary.server_step << (held_edge ? ": counted twice" : ": missing");
        }
      },
      [](const Step&, const std::vector<StepAnswer>&, const InFlight*) {});
  accounting.taken_back = device.separators_taken_back();
  return accounting;
}

TEST(DeviceAccountingTest, EveryEdgeIsCountedExactlyOnceAfterEverySummary) {
  const Accounting accounting = CheckEdgeAccounting(0);
  EXPECT_GT(accounting.summaries, 40);
  EXPECT_GT(accounting.reloads, 0) << "the case needs spatial reloads";
}

// RunLagged also checks that every summary is applied: before marginalized_at_, the
// first one naming a separator the bound had taken was rejected, and at the bound so
// was every later one (grid3d W = 100 spatial+s+lc: 23 of 34).
TEST(DeviceAccountingTest, AtTheMemoryBoundSeparatorsTheServerCountedOnComeBack) {
  const Accounting accounting = CheckEdgeAccounting(120);
  EXPECT_GT(accounting.summaries, 40);
  EXPECT_GT(accounting.taken_back, 0) << "the case needs the bound to take separators";
}

// O2: the edges the server had at `applied`'s summary plus those the device holds, as
// one nonlinear problem, started from the device's values (the server's where the
// device holds none), solved to convergence with the first pose as the gauge.
void SolveExactHistory(const PoseGraph& graph, const std::map<std::int64_t, Edge>& edges,
                       const InFlight& applied, const Server& server, const Device& device,
                       GraphProblem* o2) {
  std::set<std::int64_t> ids(applied.server_edges.begin(), applied.server_edges.end());
  for (const std::int64_t id : device.HeldEdgeIds()) ids.insert(id);
  auto add = [&](Key key) {
    if (o2->HasVariable(key)) return;
    const GraphProblem& source =
        device.problem().HasVariable(key) ? device.problem() : server.problem();
    o2->AddVariable(key, graph.pose_type(), source.Value(key));
  };
  for (const std::int64_t id : ids) {
    add(edges.at(id).from);
    add(edges.at(id).to);
    o2->AddEdge(edges.at(id));
  }
  o2->SetConstant(graph.vertices.begin()->first, true);
  ceres::Solver::Summary summary;
  o2->Solve(SparseSolverOptions(200, 1e-14, 1e-12, 1e-12), &summary);
}

struct OracleGaps {
  int answers = 0;
  double device_mean = 0.0, device_max = 0.0;  // the real-time device against O2
  double o1_mean = 0.0, o1_max = 0.0;          // its problem solved to convergence
};

// parking-garage's first 50 steps, temporal W = 100, a one-step summary delay.
OracleGaps GapsToTheExactHistory(double summary_prior_floor,
                                 std::optional<FloorScope> scope = std::nullopt) {
  const Stream stream = LoadStream("parking-garage.g2o", "temporal", 100);
  DeviceOptions real_time = stream.device;
  real_time.summary_prior_floor = summary_prior_floor;
  real_time.summary_prior_floor_scope = scope;
  DeviceOptions converged = real_time;  // O1: its own problem solved to convergence
  converged.iterations_per_step = 100;
  converged.condense_core = false;
  Device device(VariableType::kPose3, real_time), o1(VariableType::kPose3, converged);
  Server server(VariableType::kPose3, stream.server);
  OracleGaps gaps;
  RunLagged(
      stream.steps, 50, 1, &server, {&device, &o1},
      [](const SummaryMessage&, const std::vector<std::int64_t>&, const Device&) {},
      [&](const Step&, const std::vector<StepAnswer>& answers, const InFlight* applied) {
        if (applied == nullptr) return;
        GraphProblem o2;
        SolveExactHistory(stream.graph, stream.edges, *applied, server, device, &o2);
        const double device_gap = LargestTranslationGap(answers[0], o2);
        const double o1_gap = LargestTranslationGap(answers[1], o2);
        gaps.device_mean += device_gap;
        gaps.o1_mean += o1_gap;
        gaps.device_max = std::max(gaps.device_max, device_gap);
        gaps.o1_max = std::max(gaps.o1_max, o1_gap);
        ++gaps.answers;
      });
  if (gaps.answers > 0) {
    gaps.device_mean /= gaps.answers;
    gaps.o1_mean /= gaps.answers;
  }
  std::printf("floor %g: gap to O2 over %d answers: device mean %.4f max %.4f m, O1 mean "
              "%.4f max %.4f m\n",
              summary_prior_floor, gaps.answers, gaps.device_mean, gaps.device_max,
              gaps.o1_mean, gaps.o1_max);
  return gaps;
}

// With the default floor the converged device reaches O2 (measured: mean 0.00002 m, max
// 0.0008 m) and the real-time one, 10 iterations on its condensed core, stays near it
// (mean 0.0061 m, max 0.12 m).
TEST(DeviceOracleTest, ParkingGarageAnswersStayWithTheExactHistory) {
  const OracleGaps gaps = GapsToTheExactHistory(DeviceOptions().summary_prior_floor);
  ASSERT_GT(gaps.answers, 30);
  EXPECT_LT(gaps.device_mean, 0.03);
  EXPECT_LT(gaps.device_max, 0.5);
  EXPECT_LT(gaps.o1_mean, 0.005);
  EXPECT_LT(gaps.o1_max, 0.02);
}

// On SE(3) the floor also covers the core's condensed prior onto T (FloorScope::
// kAllDirections, the default there): with the summary prior's informed directions
// floored alone, the real-time device slides further along the condensed prior's weak
// directions, which the whole window's factors do not have (measured: mean 0.011 m,
// max 0.26 m against 0.0061 and 0.12).
TEST(DeviceOracleTest, FlooringTheCondensedPriorKeepsTheRealTimeDeviceCloser) {
  const double floor = DeviceOptions().summary_prior_floor;
  EXPECT_EQ(Device(VariableType::kPose3, DeviceOptions()).SummaryPriorFloorScope(),
            FloorScope::kAllDirections);
  EXPECT_EQ(Device(VariableType::kPose2, DeviceOptions()).SummaryPriorFloorScope(),
            FloorScope::kInformedDirections);
  DeviceOptions chosen;
  chosen.summary_prior_floor_scope = FloorScope::kAllDirections;
  EXPECT_EQ(Device(VariableType::kPose2, chosen).SummaryPriorFloorScope(),
            FloorScope::kAllDirections);
  const OracleGaps all = GapsToTheExactHistory(floor);
  const OracleGaps informed = GapsToTheExactHistory(floor, FloorScope::kInformedDirections);
  ASSERT_GT(all.answers, 30);
  ASSERT_EQ(all.answers, informed.answers);
  EXPECT_LT(all.device_mean, 0.75 * informed.device_mean);
  EXPECT_LT(all.device_max, 0.75 * informed.device_max);
}

// The failure the floor removes: without it, solving harder walks further from the
// exact history (measured: O1 max 3.4 m, the device's 4.0 m), to the spurious minimum
// along the summary's weakest directions.
TEST(DeviceOracleTest, WithoutTheFloorTheConvergedDeviceLeavesTheExactHistory) {
  const OracleGaps gaps = GapsToTheExactHistory(0.0);
  ASSERT_GT(gaps.answers, 30);
  EXPECT_GT(gaps.o1_max, 1.0);
  EXPECT_GT(gaps.device_max, 1.0);
}

}  // namespace
}  // namespace csslam
