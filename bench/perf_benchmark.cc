// ISSUE 6's figures as Google Benchmarks: the device's per-step solve over a whole
// stream (whole window vs condensed core, side by side), and how the server's cycle
// and the pseudo ground truth's per-step solve grow with the map (synthetic
// Manhattan worlds). Every benchmark runs once per repetition (Iterations(1)); the
// figures are counters (milliseconds), medians over repetitions where repeated.
//
//   build/bench/csslam_perf_benchmark [--benchmark_filter=...]
//   scripts/perf_scaling.sh  (the scaling table and plot)

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <sys/resource.h>

#include <benchmark/benchmark.h>

#include "bench/bench_dataset.h"
#include "datasets/g2o_io.h"
#include "datasets/pose_graph.h"
#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "estimator/initial_values.h"
#include "estimator/kept_system_solver.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/perf_report.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kPosesPerStep = kBenchPosesPerStep;

using Dataset = BenchDataset;

const Dataset& GetDataset(const std::string& file) { return GetBenchDataset(file); }

// The process's peak resident memory so far (MB; Linux reports ru_maxrss in kB): the
// benchmarks run in size order, so each scaling row's figure is its own size's peak.
double PeakRssMegabytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return 1e-3 * static_cast<double>(usage.ru_maxrss);
}

// A synthetic Manhattan world of `poses` poses (seed 1), cut into steps. The grid grows
// with the map (2.5 poses per cell, the 1k world's density on the default 20 x 20
// grid): on a fixed grid a longer run only revisits the same cells, every cell's poses
// close loops with each other and the factorization's fill grows like a dense
// matrix's (1k: 61 ms, 5k: 2.6 s, 10k: 102 s per pseudo-ground-truth step measured so).
const Dataset& GetManhattan(int poses) {
  static std::map<int, std::unique_ptr<Dataset>> cache;
  std::unique_ptr<Dataset>& entry = cache[poses];
  if (!entry) {
    entry = std::make_unique<Dataset>();
    ManhattanOptions options;
    options.poses = poses;
    options.grid_size = std::max(20, static_cast<int>(std::lround(std::sqrt(poses / 2.5))));
    entry->graph = GenerateManhattan(options, nullptr);
    entry->steps = MakeSteps(entry->graph, kPosesPerStep);
  }
  return *entry;
}

// 1. The device over a whole stream: temporal, W = 300, the paper's timing with the
// server's time fixed at 0.085 s (so both variants see the same summaries).
// Arg 0: whole-window solve, 1: condensed core.
void BM_DeviceStream(benchmark::State& state, const std::string& file) {
  const Dataset& dataset = GetDataset(file);
  if (!dataset.status.ok()) {
    state.SkipWithError(dataset.status.message().c_str());
    return;
  }
  Configuration configuration;
  ParseConfiguration("temporal", &configuration);
  PerfStreamOptions options;
  options.device.condense_core = state.range(0) == 1;
  options.simulation.fixed_server_time = true;
  options.simulation.server_time_s = 0.085;
  PerfStreamResult result;
  for (auto _ : state) {
    const Status status = RunPerfStream(dataset.graph.pose_type(), dataset.steps,
                                        configuration, options, &result);
    if (!status.ok()) state.SkipWithError(status.message().c_str());
  }
  state.counters["dev_median_ms"] = 1e3 * Quantile(result.device_solve_s, 0.5);
  state.counters["dev_p99_ms"] = 1e3 * Quantile(result.device_solve_s, 0.99);
  state.counters["dev_max_ms"] = 1e3 * Quantile(result.device_solve_s, 1.0);
  state.counters["srv_mean_ms"] = 1e3 * Mean(result.server_cycle_s);
  state.counters["srv_max_ms"] = 1e3 * Quantile(result.server_cycle_s, 1.0);
  state.counters["device_bytes"] = static_cast<double>(result.max_device_bytes);
}

BENCHMARK_CAPTURE(BM_DeviceStream, SE2_M3500, std::string("manhattan.g2o"))
    ->ArgName("condensed")
    ->Arg(0)
    ->Arg(1)
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_DeviceStream, SE3_garage, std::string("parking-garage.g2o"))
    ->ArgName("condensed")
    ->Arg(0)
    ->Arg(1)
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// Where the timed server cycles went: shares of their total wall time (the solve's
// linearizations, layout rebuilds, symbolic analyses and numeric factorizations with
// their solves; the summary's marginal), and the solve's factorizations and steps with
// the factor before reused per cycle.
struct CycleBreakdown {
  double linearize_s = 0.0, layout_s = 0.0, analysis_s = 0.0, factor_s = 0.0,
         marginal_s = 0.0;
  int factorizations = 0, reused_factors = 0;
  void Add(const ServerCycleSummary& cycle) {
    linearize_s += cycle.linearize_time_s;
    layout_s += cycle.layout_time_s;
    analysis_s += cycle.analysis_time_s;
    factor_s += cycle.factor_time_s - cycle.analysis_time_s;
    marginal_s += cycle.marginal_time_s;
    factorizations += cycle.factorizations;
    reused_factors += cycle.reused_factors;
  }
  void Report(double total, int cycles, benchmark::State* state) const {
    const auto share = [&](double s) { return total > 0.0 ? s / total : 0.0; };
    state->counters["linearize_share"] = share(linearize_s);
    state->counters["layout_share"] = share(layout_s);
    state->counters["analysis_share"] = share(analysis_s);
    state->counters["numeric_share"] = share(factor_s);
    state->counters["marginal_share"] = share(marginal_s);
    state->counters["factorizations_mean"] =
        cycles > 0 ? static_cast<double>(factorizations) / cycles : 0.0;
    state->counters["reused_mean"] =
        cycles > 0 ? static_cast<double>(reused_factors) / cycles : 0.0;
  }
};

// 2. Server cycle against map size: a temporal server (W = 300) fed the stream in
// about 10 large cycles (fast-forward, untimed) up to the last 50 steps, then in cycles
// of 5 steps, the paper's rate (timed: the mean and max over those 10 cycles).
void BM_ServerScaling(benchmark::State& state) {
  const Dataset& dataset = GetManhattan(static_cast<int>(state.range(0)));
  const std::vector<Step>& steps = dataset.steps;
  std::vector<double> cycles;
  int iterations = 0;
  double factor_s = 0.0;
  CycleBreakdown breakdown;
  std::int64_t system_bytes = 0;
  for (auto _ : state) {
    ServerOptions options;
    options.separator_size = 300;
    Server server(dataset.graph.pose_type(), options);
    const int timed_from = static_cast<int>(steps.size()) - 50;
    for (int k = 0; k < static_cast<int>(steps.size()); ++k) {
      StepMessage message;
      message.step = steps[k].index;
      message.new_poses = steps[k].new_poses;
      message.edges = steps[k].edges;
      message.file_values = steps[k].file_values;
      server.OnStep(message);
      // At most ~10 untimed cycles, then the timed ones at the paper's rate.
      const int every =
          k < timed_from ? std::max(50, static_cast<int>(steps.size()) / 10) : 5;
      if ((k + 1) % every != 0 && k + 1 != static_cast<int>(steps.size())) continue;
      const auto start = std::chrono::steady_clock::now();
      ServerCycleSummary cycle;
      server.RunCycle(&cycle);
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      if (k >= timed_from) {
        cycles.push_back(seconds);
        iterations += cycle.iterations;
        factor_s += cycle.factor_time_s;
        breakdown.Add(cycle);
        system_bytes = std::max(system_bytes, cycle.system_bytes);
      }
    }
  }
  state.counters["cycle_mean_ms"] = 1e3 * Mean(cycles);
  state.counters["cycle_max_ms"] = 1e3 * Quantile(cycles, 1.0);
  double total = 0.0;
  for (const double c : cycles) total += c;
  state.counters["factor_share"] = total > 0.0 ? factor_s / total : 0.0;
  breakdown.Report(total, static_cast<int>(cycles.size()), &state);
  state.counters["system_MB"] = 1e-6 * static_cast<double>(system_bytes);
  state.counters["peak_rss_MB"] = PeakRssMegabytes();
  state.counters["lm_iterations_mean"] =
      cycles.empty() ? 0.0 : static_cast<double>(iterations) / cycles.size();
  state.counters["poses"] = dataset.graph.NumPoses();
}

// 2b. The server over a whole bundled stream (temporal, W = 300, the device's
// variables not modelled), one cycle every `state.range(0)` steps from the first step
// to the last (2: about the rate with measured server time on M3500): every cycle
// timed, its solve's share, and the final cost (for before/after identity checks).
void BM_ServerStream(benchmark::State& state, const std::string& file) {
  const Dataset& dataset = GetDataset(file);
  if (!dataset.status.ok()) {
    state.SkipWithError(dataset.status.message().c_str());
    return;
  }
  const std::vector<Step>& steps = dataset.steps;
  const int every = static_cast<int>(state.range(0));
  std::vector<double> cycles;
  double solve_s = 0.0;
  double factor_s = 0.0;
  std::int64_t system_bytes = 0;
  double final_cost = 0.0;
  int iterations = 0;
  CycleBreakdown breakdown;
  for (auto _ : state) {
    cycles.clear();
    solve_s = 0.0;
    factor_s = 0.0;
    iterations = 0;
    breakdown = CycleBreakdown();
    ServerOptions options;
    options.separator_size = 300;
    Server server(dataset.graph.pose_type(), options);
    for (int k = 0; k < static_cast<int>(steps.size()); ++k) {
      StepMessage message;
      message.step = steps[k].index;
      message.new_poses = steps[k].new_poses;
      message.edges = steps[k].edges;
      message.file_values = steps[k].file_values;
      server.OnStep(message);
      if ((k + 1) % every != 0 && k + 1 != static_cast<int>(steps.size())) continue;
      const auto start = std::chrono::steady_clock::now();
      ServerCycleSummary cycle;
      server.RunCycle(&cycle);
      cycles.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      solve_s += cycle.solve_time_s;
      factor_s += cycle.factor_time_s;
      system_bytes = std::max(system_bytes, cycle.system_bytes);
      iterations += cycle.iterations;
      breakdown.Add(cycle);
      final_cost = cycle.final_cost;
    }
  }
  double total = 0.0;
  for (const double c : cycles) total += c;
  state.counters["cycle_mean_ms"] = 1e3 * Mean(cycles);
  state.counters["cycle_p90_ms"] = 1e3 * Quantile(cycles, 0.9);
  state.counters["cycle_max_ms"] = 1e3 * Quantile(cycles, 1.0);
  state.counters["solve_share"] = total > 0.0 ? solve_s / total : 0.0;
  state.counters["factor_share"] = total > 0.0 ? factor_s / total : 0.0;
  breakdown.Report(total, static_cast<int>(cycles.size()), &state);
  state.counters["system_MB"] = 1e-6 * static_cast<double>(system_bytes);
  state.counters["peak_rss_MB"] = PeakRssMegabytes();
  state.counters["iterations_mean"] =
      cycles.empty() ? 0.0 : static_cast<double>(iterations) / cycles.size();
  state.counters["final_cost"] = final_cost;
}

BENCHMARK_CAPTURE(BM_ServerStream, M3500, std::string("manhattan.g2o"))
    ->ArgName("every")
    ->Arg(2)
    ->Iterations(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// 3. The pseudo ground truth's per-step solve against map size: the batch problem of
// all but the last step solved to the PGT's tolerance (untimed), then the last step
// added and solved warm-started (timed), as ComputePseudoGroundTruth does each step.
void BM_PseudoGroundTruthStep(benchmark::State& state) {
  const Dataset& dataset = GetManhattan(static_cast<int>(state.range(0)));
  const std::vector<Step>& steps = dataset.steps;
  double seconds = 0.0;
  int lm_iterations = 0;
  for (auto _ : state) {
    GraphProblem problem;
    KeptSystemSolver solver{PseudoGroundTruthOptions().solver};
    for (size_t k = 0; k + 1 < steps.size(); ++k) {
      AddStep(steps[k], dataset.graph.pose_type(), &problem);
    }
    solver.Solve(&problem);
    AddStep(steps.back(), dataset.graph.pose_type(), &problem);
    const auto start = std::chrono::steady_clock::now();
    const KeptSystemSolverSummary summary = solver.Solve(&problem);
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    lm_iterations = summary.iterations;
  }
  state.counters["step_solve_ms"] = 1e3 * seconds;
  state.counters["lm_iterations"] = lm_iterations;
  state.counters["steps"] = static_cast<double>(steps.size());
  // The whole pseudo ground truth repeats that solve once per step, on a map that
  // grows to this size: at most steps x step_solve.
  state.counters["pgt_bound_s"] = seconds * static_cast<double>(steps.size());
}

void ScalingSizes(benchmark::internal::Benchmark* b) {
  for (const int poses : {1000, 2000, 5000, 10000, 20000, 50000}) b->Arg(poses);
  b->ArgName("poses")->Iterations(1)->Unit(benchmark::kMillisecond)->UseRealTime();
}
BENCHMARK(BM_ServerScaling)->Apply(ScalingSizes);
BENCHMARK(BM_PseudoGroundTruthStep)->Apply(ScalingSizes);

}  // namespace
}  // namespace csslam
