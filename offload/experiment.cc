#include "offload/experiment.h"

#include <memory>

#include "offload/threaded_runtime.h"

namespace csslam {

Status RunExperiment(VariableType type, const std::vector<Step>& steps,
                     const PseudoGroundTruth& ground_truth,
                     const Configuration& configuration, const ExperimentOptions& options,
                     const std::function<void(int, int)>& progress, RunMetrics* metrics,
                     SimulationResult* result) {
  std::string error;
  DeviceOptions device_options;
  device_options.mode = configuration.device_mode;
  device_options.window_size = options.separator_size;
  device_options.iterations_per_step = options.device_iterations;
  device_options.condense_core = options.device_condense_core;
  device_options.recenter_inline = options.device_recenter_inline;
  if (!device_options.IsValid(&error)) return Status::Error(error);
  ServerOptions server_options;
  ApplyConfiguration(configuration, &server_options);
  server_options.separator_size = options.separator_size;
  server_options.max_iterations = options.server_iterations;
  server_options.function_tolerance = options.server_function_tolerance;
  server_options.include_linear_term = options.include_linear_term;
  server_options.sparse_linear_term = options.sparse_linear_term;
  server_options.summary_sparsification = options.summary_sparsification;
  if (!server_options.IsValid(&error)) return Status::Error(error);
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
