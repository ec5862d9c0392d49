#ifndef CSSLAM_OFFLOAD_EXPERIMENT_H_
#define CSSLAM_OFFLOAD_EXPERIMENT_H_

#include <functional>
#include <vector>

#include "base/status.h"
#include "datasets/step_stream.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/metrics.h"
#include "offload/server.h"
#include "offload/simulation.h"

namespace csslam {

struct ExperimentOptions {
  int separator_size = 300;     ///< W: separators, and the device's fixed-lag window
  // The device's and the server's settings (iterations, ablations: condense_core,
  // include_linear_term, ...) but for what the configuration and W set
  // (ApplyConfiguration).
  DeviceOptions device;
  ServerOptions server;
  SimulationOptions simulation;
  // The two-thread runtime with a real clock instead of the simulated one (its
  // server time is always measured; simulation.fixed_server_time is ignored).
  bool threaded = false;
  double realtime_factor = 1.0;  ///< threaded: virtual seconds per real second
};

// One configuration on one dataset in the simulated runtime, scored against the
// pseudo ground truth.
Status RunExperiment(VariableType type, const std::vector<Step>& steps,
                     const PseudoGroundTruth& ground_truth,
                     const Configuration& configuration, const ExperimentOptions& options,
                     const std::function<void(int, int)>& progress, RunMetrics* metrics,
                     SimulationResult* result);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_EXPERIMENT_H_
