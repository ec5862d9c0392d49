#ifndef CSSLAM_OFFLOAD_PERF_REPORT_H_
#define CSSLAM_OFFLOAD_PERF_REPORT_H_

#include <cstdint>
#include <vector>

#include "base/status.h"
#include "datasets/step_stream.h"
#include "offload/configuration.h"
#include "offload/device.h"
#include "offload/server.h"
#include "offload/simulation.h"

namespace csslam {

// Cost of one configuration on one stream, without scoring (no pseudo ground truth):
// what `csslam_bench --perf` and bench/perf_benchmark.cc report. The device and server
// options are those of RunExperiment, plus the switches the optimizations added, so
// that before and after run side by side in one process.
struct PerfStreamOptions {
  int separator_size = 300;  ///< W
  // The device's switches (condense_core, inline_relinearization, ...) and the server's
  // settings but for what the configuration and W set (ApplyConfiguration).
  DeviceOptions device;
  ServerOptions server;
  SimulationOptions simulation;
};

struct PerfStreamResult {
  std::vector<double> device_solve_s;  ///< per step
  std::vector<double> summary_apply_s;  ///< per step with a summary applied before it
  std::vector<double> maintenance_s;    ///< per step: the device's work after its answer
  // Per step, where its solve went: the window solve's parts, and the core's
  // relinearizations inside the step (DeviceSolver).
  std::vector<WindowSolverSummary> window;
  std::vector<double> relinearization_s;
  std::vector<double> server_cycle_s;  ///< per cycle, measured wall time
  std::int64_t max_device_bytes = 0;   ///< Device::EstimatorBytes, largest over steps
  int summaries_applied = 0;
  int summaries_rejected = 0;
};

Status RunPerfStream(VariableType type, const std::vector<Step>& steps,
                     const Configuration& configuration, const PerfStreamOptions& options,
                     PerfStreamResult* result);

// The q-quantile (0..1) of `values` by the nearest rank; 0 when empty.
double Quantile(std::vector<double> values, double q);
double Mean(const std::vector<double>& values);

// The device's step times of one run as `csslam_bench --perf` reports them (s): the
// mean (the figure issue 21's targets name beside the p99), the median, the p99 by the
// nearest rank and the max; all 0 for a run without steps.
struct StepTimeFigures {
  double mean = 0.0;
  double median = 0.0;
  double p99 = 0.0;
  double max = 0.0;
};
StepTimeFigures SummarizeStepTimes(const std::vector<double>& step_s);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_PERF_REPORT_H_
