// Batch solve time on the bundled g2o datasets and the cost of generating the
// pseudo ground truth (estimator/pseudo_ground_truth.h) without its cache.
//
//   build/bench/csslam_batch_benchmark [--benchmark_filter=...]
//
// Files are read outside the timed loop; only the solve is timed.

#include <string>

#include <benchmark/benchmark.h>
#include <glog/logging.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_graph.h"
#include "base/status.h"
#include "estimator/batch_solver.h"
#include "estimator/pseudo_ground_truth.h"

namespace csslam {
namespace {

std::string DataPath(const std::string& file) {
  return std::string(CSSLAM_DATA_DIR) + "/" + file;
}

// Reads `file` into `graph`; on failure marks the benchmark skipped.
bool LoadGraph(benchmark::State& state, const std::string& file, PoseGraph* graph) {
  const Status status = ReadG2o(DataPath(file), G2oReadOptions(), graph);
  if (!status.ok()) {
    state.SkipWithError(status.message().c_str());
    return false;
  }
  return true;
}

// One full batch Levenberg-Marquardt solve from the file's initial values.
void BM_BatchSolve(benchmark::State& state, const std::string& file) {
  PoseGraph graph;
  if (!LoadGraph(state, file, &graph)) return;
  BatchSolverSummary summary;
  for (auto _ : state) {
    summary = SolvePoseGraph(graph, BatchSolverOptions(), nullptr);
    benchmark::DoNotOptimize(summary);
  }
  if (!summary.usable) {
    state.SkipWithError(("solution not usable: " + summary.termination).c_str());
    return;
  }
  state.counters["lm_iterations"] = summary.iterations;
  state.counters["final_cost"] = summary.final_cost;
}

BENCHMARK_CAPTURE(BM_BatchSolve, manhattan, std::string("manhattan.g2o"))
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();
BENCHMARK_CAPTURE(BM_BatchSolve, parking_garage, std::string("parking-garage.g2o"))
    ->Unit(benchmark::kMillisecond)
    ->Repetitions(5)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();

// Pseudo ground truth: one warm-started batch solve per step, no cache.
void BM_PseudoGroundTruth(benchmark::State& state, const std::string& file) {
  PoseGraph graph;
  if (!LoadGraph(state, file, &graph)) return;
  PseudoGroundTruthOptions options;
  options.cache_dir.clear();  // always compute
  options.poses_per_step = static_cast<int>(state.range(0));
  int steps = 0;
  for (auto _ : state) {
    PseudoGroundTruth pgt;
    const Status status = ComputePseudoGroundTruth(graph, options, &pgt);
    if (!status.ok()) {
      state.SkipWithError(status.message().c_str());
      return;
    }
    steps = static_cast<int>(pgt.new_pose_values.size());
    benchmark::DoNotOptimize(pgt);
  }
  state.counters["steps"] = steps;
}

BENCHMARK_CAPTURE(BM_PseudoGroundTruth, manhattan, std::string("manhattan.g2o"))
    ->ArgName("poses_per_step")
    ->Arg(10)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->UseRealTime();

}  // namespace
}  // namespace csslam
