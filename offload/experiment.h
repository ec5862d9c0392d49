#ifndef CSSLAM_OFFLOAD_EXPERIMENT_H_
#define CSSLAM_OFFLOAD_EXPERIMENT_H_

#include <functional>
#include <vector>

#include "datasets/status.h"
#include "datasets/step_stream.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/metrics.h"
#include "offload/server.h"
#include "offload/simulation.h"

namespace csslam {

struct ExperimentOptions {
  int separator_size = 300;     ///< W: separators, and the device's fixed-lag window
  int device_iterations = 10;
  bool device_condense_core = true;  ///< ablation: false solves the whole window
  bool device_recenter_inline = false;  ///< DeviceOptions::recenter_inline
  int server_iterations = 20;
  double server_function_tolerance = 1e-10;
  bool include_linear_term = true;  ///< ablation: false drops g from summaries
  bool sparse_linear_term = true;   ///< ablation: false centres sparse pieces at x̄
  SparsificationOptions summary_sparsification = ServerOptions().summary_sparsification;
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
