#ifndef CSSLAM_OFFLOAD_SIMULATION_H_
#define CSSLAM_OFFLOAD_SIMULATION_H_

#include <cstdint>
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "datasets/step_stream.h"
#include "offload/device.h"
#include "offload/server.h"
#include "offload/server_time_trace.h"

namespace csslam {

// The time model of docs/concepts.md on a virtual clock.
struct SimulationOptions {
  double step_period_s = 0.02;
  double comm_lag_s = 0.01;      ///< each way
  // The server back end's time per cycle: measured wall time (the front end's
  // packages measured too), or fixed (repeatable; packages then take no time).
  bool fixed_server_time = false;
  double server_time_s = 0.0;
  // Unless empty (and not fixed): step k comes at trace.step_s[k], a cycle takes
  // trace.CycleTime(its server step) and the package of step s trace.package_s[s]
  // (the period and measured times where the trace has no entry).
  ServerTimeTrace trace;
  int max_steps = 0;             ///< 0: all steps
  // Steps at which the device's window and the server's estimate are recorded (for
  // the map figure).
  std::vector<int> snapshot_steps;

  bool IsValid(std::string* error) const;
};

// Checks a stream's timing options (shared by the runtimes): step period finite and
// > 0, lag finite and >= 0, max_steps >= 0.
bool IsValidTiming(double step_period_s, double comm_lag_s, int max_steps,
                   std::string* error);

struct StepRecord {
  StepAnswer answer;
  double time_s = 0.0;
  int summaries_applied_before = 0;  ///< summaries applied at this step
  // At snapshot steps: every device variable, and the server's estimate.
  std::map<Key, Eigen::VectorXd> device_window;
  std::map<Key, Eigen::VectorXd> server_estimate;
};

struct SimulationResult {
  std::vector<StepRecord> steps;
  std::vector<double> server_times_s;          ///< per cycle
  std::vector<double> server_measured_s;       ///< per cycle, wall time even when fixed
  std::vector<std::int64_t> summary_floats;    ///< per summary sent
  int summaries_sent = 0;
  int packages_sent = 0;                        ///< early loop-closure packages
  std::vector<double> package_times_s;          ///< front-end wall time per package sent
  int packages_applied = 0;
  std::int64_t summary_floats_packages = 0;     ///< floats of all packages
  int summaries_applied = 0;
  int summaries_rejected = 0;
  std::map<std::string, int> rejection_reasons;
  std::int64_t max_device_bytes = 0;
  std::map<Key, Eigen::VectorXd> server_estimate;  ///< at the end
};

// The counters of `device` and the final estimate of `server` (may be null) into
// `result`, at the end of a run of either runtime.
void CollectFinalState(const Device& device, const Server* server, SimulationResult* result);

// Drives a device and (unless null: fixed-lag) a server through `steps` on the
// virtual clock: at t_k = k·period the device ingests step k and forwards it (it
// reaches the server at t_k + lag); an idle server starts a cycle on whatever has
// arrived, which ends t_b later; its summary reaches the device lag after that, and
// its estimate reaches the front end then; the front end builds the loop-closure
// packages one step at a time in arrival order (with measured server time each costs
// its wall time, with fixed server time nothing); the device applies every message
// that has arrived by t_k, then solves. Events at
// one instant are taken in that causal order. `progress` (may be empty) is called
// after every step.
SimulationResult RunSimulation(const std::vector<Step>& steps, Device* device,
                               Server* server, const SimulationOptions& options,
                               const std::function<void(int step, int total)>& progress);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SIMULATION_H_
