#ifndef CSSLAM_OFFLOAD_MAP_EXPERIMENT_H_
#define CSSLAM_OFFLOAD_MAP_EXPERIMENT_H_

#include <functional>
#include <vector>

#include "base/status.h"
#include "datasets/multi_device.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/configuration.h"
#include "offload/experiment.h"
#include "offload/map_simulation.h"
#include "offload/metrics.h"

namespace csslam {

struct MapExperimentResult {
  // Per device: together (one shared map) and, when asked, alone (a session of its own
  // on a Server, as today), both scored against the same joint reference.
  std::vector<RunMetrics> together;
  std::vector<RunMetrics> alone;
  MapSimulationResult map;
  Statistic server_time_s;  ///< the shared map's cycles (as the clock took them)
  Statistic server_measured_s;  ///< ... their wall time
  Statistic server_solve_s;     ///< ... of which the joint solve
  Statistic server_summary_s;   ///< ... and the devices' summaries
};

// One configuration on a multi-device data set in the simulated runtime (RunMapSimulation
// for together, RunSimulation per device for alone), each device scored against
// `truth[d]` (ComputeJointGroundTruth). `options` as RunExperiment's (threaded is not
// supported); the configuration must use a server.
Status RunMapExperiment(const MultiDeviceGraph& graph, const std::vector<PseudoGroundTruth>& truth,
                        const Configuration& configuration, const ExperimentOptions& options,
                        int poses_per_step, bool alone,
                        const std::function<void(int, int)>& progress,
                        MapExperimentResult* result);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_MAP_EXPERIMENT_H_
