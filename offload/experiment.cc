#include "offload/experiment.h"

#include <memory>

#include "offload/threaded_runtime.h"

namespace csslam {

Status RunExperiment(VariableType type, const std::vector<Step>& steps,
                     const PseudoGroundTruth& ground_truth,
                     const Configuration& configuration, const ExperimentOptions& options,
                     const std::function<void(int, int)>& progress, RunMetrics* metrics,
                     SimulationResult* result) {
  DeviceOptions device_options = options.device;
  ServerOptions server_options = options.server;
  const Status configured = ApplyConfiguration(configuration, options.separator_size,
                                               &device_options, &server_options);
  if (!configured.ok()) return configured;
  std::string error;
  if (!options.simulation.IsValid(&error)) return Status::Error(error);
  if (ground_truth.new_pose_values.size() != steps.size()) {
    return Status::Error("pseudo ground truth has " +
                         std::to_string(ground_truth.new_pose_values.size()) +
                         " steps, the stream " + std::to_string(steps.size()));
  }
  Device device(type, device_options);
  std::unique_ptr<Server> server;
  if (configuration.uses_server) server = std::make_unique<Server>(type, server_options);
  if (options.threaded) {
    ThreadedRuntimeOptions threaded;
    threaded.step_period_s = options.simulation.step_period_s;
    threaded.comm_lag_s = options.simulation.comm_lag_s;
    threaded.realtime_factor = options.realtime_factor;
    threaded.max_steps = options.simulation.max_steps;
    if (!threaded.IsValid(&error)) return Status::Error(error);
    *result = RunThreaded(steps, &device, server.get(), threaded, progress);
  } else {
    *result = RunSimulation(steps, &device, server.get(), options.simulation, progress);
  }
  *metrics = ComputeMetrics(*result, steps, ground_truth);
  return Status::Ok();
}

}  // namespace csslam
