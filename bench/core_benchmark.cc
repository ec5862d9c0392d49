// Hot paths of the offloaded estimator on the bundled g2o datasets: the device's
// per-step update, one server back-end cycle, the sparse (and dense) marginalization
// of the history and the sparsification of its marginal.
//
//   build/bench/csslam_core_benchmark [--benchmark_filter=...]
//
// Files are read (and the M3500 batch solution computed) once per process, outside
// every timed loop. Steps are MakeSteps(graph, 10).

#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include "bench/bench_dataset.h"
#include "datasets/g2o_io.h"
#include "datasets/pose_graph.h"
#include "base/status.h"
#include "datasets/step_stream.h"
#include "estimator/batch_solver.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "estimator/marginalization.h"
#include "estimator/sparsification.h"
#include "offload/device.h"
#include "offload/device_step.h"
#include "offload/messages.h"
#include "offload/separators.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kPosesPerStep = kBenchPosesPerStep;
constexpr int kSummaryEvery = 5;  // steps between server cycles while warming up

using Dataset = BenchDataset;

const Dataset& GetDataset(const std::string& file) { return GetBenchDataset(file); }

const Dataset* LoadDataset(benchmark::State& state, const std::string& file) {
  const Dataset& dataset = GetDataset(file);
  if (!dataset.status.ok()) {
    state.SkipWithError(dataset.status.message().c_str());
    return nullptr;
  }
  return &dataset;
}

// ---------------------------------------------------------------------------------
// 1. Device step: AddStep + Solve after a warm-up against a real server.

// The device is driven as the simulation does, without lag: AddStep -> Server::OnStep,
// every kSummaryEvery steps RunCycle -> ApplySummary, then Solve. After `warmup`
// steps the server is no longer fed and only the device's AddStep + Solve of each
// following step is timed.
void BM_DeviceStep(benchmark::State& state, const std::string& file, int warmup) {
  const Dataset* dataset = LoadDataset(state, file);
  if (dataset == nullptr) return;
  const std::vector<Step>& steps = dataset->steps;
  const VariableType type = dataset->graph.pose_type();
  const int window = static_cast<int>(state.range(0));
  if (static_cast<int>(steps.size()) <= warmup) {
    state.SkipWithError("fewer steps than the warm-up");
    return;
  }

  DeviceOptions device_options;
  device_options.mode = DeviceOptions::Mode::kMarginal;
  device_options.window_size = window;
  ServerOptions server_options;
  server_options.policy = SeparatorPolicy::kTemporal;
  server_options.separator_size = window;
  Device device(type, device_options);
  Server server(type, server_options);
  int summaries_rejected = 0;
  for (int k = 0; k < warmup; ++k) {
    const DeviceStepOutcome outcome = RunDeviceStep(
        steps[k], [&server](StepMessage up) { server.OnStep(up); },
        [&]() {
          DeviceInbox inbox;
          if ((k + 1) % kSummaryEvery != 0) return inbox;
          std::optional<SummaryMessage> summary = server.RunCycle();
          if (summary.has_value()) inbox.summaries.push_back(std::move(*summary));
          return inbox;
        },
        &device);
    for (const SummaryOutcome& s : outcome.summaries) summaries_rejected += s.applied ? 0 : 1;
  }
  const int summaries_applied = device.summaries_applied();

  std::size_t next = static_cast<std::size_t>(warmup);
  double variables = 0.0;
  double factors = 0.0;
  std::int64_t timed_steps = 0;
  for (auto _ : state) {
    if (next >= steps.size()) {
      state.SkipWithError("ran out of steps: lower --benchmark_min_time");
      break;
    }
    StepAnswer answer = RunDeviceStep(steps[next], nullptr, nullptr, &device).answer;
    benchmark::DoNotOptimize(answer);
    variables += answer.variables;
    factors += answer.factors;
    ++timed_steps;
    ++next;
  }
  if (timed_steps > 0) {
    state.counters["variables"] = variables / static_cast<double>(timed_steps);
    state.counters["factors"] = factors / static_cast<double>(timed_steps);
  }
  state.counters["warmup_summaries"] = summaries_applied;
  state.counters["warmup_rejected"] = summaries_rejected;
  state.counters["last_step"] = static_cast<double>(next);
}

BENCHMARK_CAPTURE(BM_DeviceStep, SE2, std::string("manhattan.g2o"), 150)
    ->ArgName("W")
    ->Arg(300)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();
// parking-garage has 1661 poses, i.e. 167 steps: a 150-step warm-up would leave only
// 17 to time, so the SE(3) variant warms up over 100 steps (1000 poses, above 4 W)
// and times at most 67. W=150, not 300: at W=300 this variant alone took over 2 min
// (about 1.5 s per device step; bench/RESULTS.md).
BENCHMARK_CAPTURE(BM_DeviceStep, SE3, std::string("parking-garage.g2o"), 100)
    ->ArgName("W")
    ->Arg(150)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();

// ---------------------------------------------------------------------------------
// 2. Server cycle on an N-step history.

// The server is fed the first N steps straight from the file (StepMessage built from
// each Step; `held` empty: no device), with a cycle every kSummaryEvery steps and one
// at the end so nothing is pending; each timed iteration is the cycle that integrates
// the next step (its OnStep untimed).
StepMessage ToMessage(const Step& step) {
  StepMessage message;
  message.step = step.index;
  message.new_poses = step.new_poses;
  message.edges = step.edges;
  message.file_values = step.file_values;
  return message;
}

void BM_ServerCycle(benchmark::State& state) {
  const Dataset* dataset = LoadDataset(state, "manhattan.g2o");
  if (dataset == nullptr) return;
  const std::vector<Step>& steps = dataset->steps;
  const int history = static_cast<int>(state.range(0));
  if (history >= static_cast<int>(steps.size())) {
    state.SkipWithError("no step left after the history");
    return;
  }
  ServerOptions options;
  options.policy = SeparatorPolicy::kTemporal;
  options.separator_size = 300;
  Server server(dataset->graph.pose_type(), options);
  for (int k = 0; k < history; ++k) {
    server.OnStep(ToMessage(steps[k]));
    if ((k + 1) % kSummaryEvery == 0) server.RunCycle();
  }
  if (server.HasPendingSteps()) server.RunCycle();

  std::size_t next = static_cast<std::size_t>(history);
  double iterations = 0.0;
  double boundary = 0.0;
  int failed = 0;
  std::int64_t cycles = 0;
  for (auto _ : state) {
    if (next >= steps.size()) {
      state.SkipWithError("ran out of steps");
      break;
    }
    state.PauseTiming();
    server.OnStep(ToMessage(steps[next]));
    state.ResumeTiming();
    ServerCycleSummary cycle;
    std::optional<SummaryMessage> summary = server.RunCycle(&cycle);
    benchmark::DoNotOptimize(summary);
    if (!summary.has_value()) ++failed;
    iterations += cycle.iterations;
    boundary += cycle.boundary_size;
    ++cycles;
    ++next;
  }
  if (cycles > 0) {
    state.counters["lm_iterations"] = iterations / static_cast<double>(cycles);
    state.counters["boundary"] = boundary / static_cast<double>(cycles);
  }
  state.counters["no_summary"] = failed;
  state.counters["poses"] = server.problem().NumVariables();
}

// manhattan.g2o has 3500 poses = 350 steps: a 350-step history leaves no step to
// feed, so the full-dataset case is 349 steps + 1. One iteration per repetition (a
// fresh server each), so every sample is the cycle at exactly that history.
BENCHMARK(BM_ServerCycle)
    ->ArgName("N")
    ->Arg(175)
    ->Arg(349)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();

// ---------------------------------------------------------------------------------
// 3. Marginalization of the history of the M3500 batch solution.

// A marginalization problem: the solution's first `poses` poses and the edges among
// them, the first pose constant; H = those poses but the last `kept` (the constant
// gauge excluded, it has no tangent columns), factors = those touching H, B = the
// non-constant variables outside H that these factors touch.
struct MarginalizationCase {
  Status status;
  std::unique_ptr<GraphProblem> problem;
  std::vector<Key> eliminate;
  std::vector<Key> keep;
  std::vector<FactorId> factors;
};

const PoseGraph* M3500Solution(Status* status) {
  static Status solve_status;
  static std::unique_ptr<PoseGraph> solution;
  if (!solution) {
    solution = std::make_unique<PoseGraph>();
    const Dataset& dataset = GetDataset("manhattan.g2o");
    if (!dataset.status.ok()) {
      solve_status = dataset.status;
    } else {
      const BatchSolverSummary summary =
          SolvePoseGraph(dataset.graph, BatchSolverOptions(), solution.get());
      if (!summary.usable) {
        solve_status = Status::Error("M3500 batch solve: " + summary.termination);
      }
    }
  }
  *status = solve_status;
  return solve_status.ok() ? solution.get() : nullptr;
}

std::unique_ptr<MarginalizationCase> BuildCase(int poses, int kept) {
  auto c = std::make_unique<MarginalizationCase>();
  const PoseGraph* solution = M3500Solution(&c->status);
  if (solution == nullptr) return c;
  const std::vector<Key> keys = solution->OrderedKeys();
  if (poses > static_cast<int>(keys.size()) || kept >= poses) {
    c->status = Status::Error("prefix larger than the dataset");
    return c;
  }
  const std::vector<Key> prefix(keys.begin(), keys.begin() + poses);
  const std::set<Key> in_prefix(prefix.begin(), prefix.end());
  c->problem = std::make_unique<GraphProblem>();
  for (const Key key : prefix) {
    const Vertex& vertex = solution->vertices.at(key);
    c->problem->AddVariable(key, vertex.type, vertex.value);
  }
  c->problem->SetConstant(prefix.front(), true);
  for (const Edge& edge : solution->edges) {
    if (in_prefix.count(edge.from) && in_prefix.count(edge.to)) c->problem->AddEdge(edge);
  }
  std::set<Key> historic;
  for (int i = 0; i < poses - kept; ++i) {
    if (!c->problem->IsConstant(prefix[i])) {
      c->eliminate.push_back(prefix[i]);
      historic.insert(prefix[i]);
    }
  }
  std::set<FactorId> factors;
  for (int i = 0; i < poses - kept; ++i) {
    for (const FactorId id : c->problem->FactorsOf(prefix[i])) factors.insert(id);
  }
  c->factors.assign(factors.begin(), factors.end());
  std::set<Key> boundary;
  for (const FactorId id : c->factors) {
    for (const Key key : c->problem->FactorKeys(id)) {
      if (!historic.count(key) && !c->problem->IsConstant(key)) boundary.insert(key);
    }
  }
  c->keep.assign(boundary.begin(), boundary.end());
  return c;
}

const MarginalizationCase& GetCase(int poses) {
  static std::map<int, std::unique_ptr<MarginalizationCase>> cache;
  std::unique_ptr<MarginalizationCase>& entry = cache[poses];
  if (!entry) entry = BuildCase(poses, 300);
  return *entry;
}

constexpr int kAllPoses = 3500;
constexpr int kDensePrefix = 1000;

template <Status (*Marginalize)(const GraphProblem&, const std::vector<FactorId>&,
                                const std::vector<Key>&, const std::vector<Key>&,
                                LinearizedMarginal*)>
void BM_Marginalize(benchmark::State& state) {
  const MarginalizationCase& c = GetCase(static_cast<int>(state.range(0)));
  if (!c.status.ok()) {
    state.SkipWithError(c.status.message().c_str());
    return;
  }
  for (auto _ : state) {
    LinearizedMarginal marginal;
    const Status status = Marginalize(*c.problem, c.factors, c.eliminate, c.keep, &marginal);
    if (!status.ok()) {
      state.SkipWithError(status.message().c_str());
      break;
    }
    benchmark::DoNotOptimize(marginal);
  }
  state.counters["H"] = static_cast<double>(c.eliminate.size());
  state.counters["B"] = static_cast<double>(c.keep.size());
  state.counters["factors"] = static_cast<double>(c.factors.size());
}

void BM_MarginalizeSparse(benchmark::State& state) {
  BM_Marginalize<MarginalizeSparse>(state);
}
void BM_MarginalizeDense(benchmark::State& state) {
  BM_Marginalize<MarginalizeDense>(state);
}

BENCHMARK(BM_MarginalizeSparse)
    ->ArgName("poses")
    ->Arg(kAllPoses)
    ->Arg(kDensePrefix)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();
BENCHMARK(BM_MarginalizeDense)
    ->ArgName("poses")
    ->Arg(kDensePrefix)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();

// ---------------------------------------------------------------------------------
// 4. Sparsification of the full-M3500 marginal of 3.

struct SparsifyCase {
  Status status;
  LinearizedMarginal marginal;
};

const SparsifyCase& GetSparsifyCase() {
  static std::unique_ptr<SparsifyCase> entry;
  if (!entry) {
    entry = std::make_unique<SparsifyCase>();
    const MarginalizationCase& c = GetCase(kAllPoses);
    entry->status = c.status;
    if (entry->status.ok()) {
      entry->status =
          MarginalizeSparse(*c.problem, c.factors, c.eliminate, c.keep, &entry->marginal);
    }
  }
  return *entry;
}

void BM_Sparsify(benchmark::State& state, SparsificationMethod method) {
  const SparsifyCase& c = GetSparsifyCase();
  if (!c.status.ok()) {
    state.SkipWithError(c.status.message().c_str());
    return;
  }
  std::size_t pieces_count = 0;
  for (auto _ : state) {
    std::vector<LinearizedMarginal> pieces;
    const Status status = Sparsify(c.marginal, method, SparsificationOptions(), &pieces);
    if (!status.ok()) {
      state.SkipWithError(status.message().c_str());
      break;
    }
    pieces_count = pieces.size();
    benchmark::DoNotOptimize(pieces);
  }
  state.counters["B"] = static_cast<double>(c.marginal.keys.size());
  state.counters["dim"] = c.marginal.TangentDimension();
  state.counters["pieces"] = static_cast<double>(pieces_count);
}

BENCHMARK_CAPTURE(BM_Sparsify, GlobalPriors, SparsificationMethod::kGlobalPriors)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_Sparsify, ChowLiuTree, SparsificationMethod::kChowLiuTree)
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();

}  // namespace
}  // namespace csslam
