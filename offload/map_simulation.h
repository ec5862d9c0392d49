#ifndef CSSLAM_OFFLOAD_MAP_SIMULATION_H_
#define CSSLAM_OFFLOAD_MAP_SIMULATION_H_

#include <functional>
#include <vector>

#include "datasets/step_stream.h"
#include "offload/device.h"
#include "offload/map_server.h"
#include "offload/simulation.h"

namespace csslam {

struct MapSimulationResult {
  // Per device, as RunSimulation's result for one device: its steps and counters, the
  // floats of the summaries sent to it, and (shared by all) the server's cycle times.
  std::vector<SimulationResult> devices;
  std::vector<double> server_times_s;     ///< per cycle, as the clock took it
  std::vector<double> server_measured_s;  ///< per cycle, wall time even when fixed
  std::vector<double> server_solve_s;     ///< ... of which the joint solve
  std::vector<double> server_summary_s;   ///< ... and the devices' summaries
  int ties = 0;                           ///< frames tied by inter-device edges
  int inter_device_edges = 0;             ///< that entered the map
  int summary_failures = 0;               ///< device summaries the server could not form
};

// Drives K devices and one MapServer through their streams on the virtual clock of
// RunSimulation (docs/concepts.md, "Time model"), all devices stepping together: at
// t_k = k·period every device with a step k ingests it and forwards it (it reaches the
// server at t_k + lag); an idle server starts a cycle on whatever has arrived, which
// ends t_b later; each device's summary reaches it lag after that. At one instant the
// causal order is: every device's step reaches the server, the cycle ends, the
// summaries reach the devices, the devices solve (so with zero lag and zero server
// time every device sees the summary of all devices' step k before solving it).
// `steps[d]` is device d's stream; `devices[d]` its device. Fixed or measured server
// time as `options` (its trace and snapshot steps are not used).
MapSimulationResult RunMapSimulation(const std::vector<std::vector<Step>>& steps,
                                     const std::vector<Device*>& devices, MapServer* server,
                                     const SimulationOptions& options,
                                     const std::function<void(int step, int total)>& progress);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_MAP_SIMULATION_H_
