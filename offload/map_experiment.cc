#include "offload/map_experiment.h"

#include <memory>

namespace csslam {

Status RunMapExperiment(const MultiDeviceGraph& graph, const std::vector<PseudoGroundTruth>& truth,
                        const Configuration& configuration, const ExperimentOptions& options,
                        int poses_per_step, bool alone,
                        const std::function<void(int, int)>& progress,
                        MapExperimentResult* result) {
  *result = MapExperimentResult();
  const int num_devices = static_cast<int>(graph.devices.size());
  if (num_devices < 1) return Status::Error("a shared map needs at least one device");
  if (truth.size() != graph.devices.size()) {
    return Status::Error("the joint reference has " + std::to_string(truth.size()) +
                         " devices, the data set " + std::to_string(num_devices));
  }
  if (!configuration.uses_server) {
    return Status::Error(configuration.name + " uses no server: there is no map to share");
  }
  if (options.threaded) return Status::Error("a shared map runs in the simulated runtime only");
  DeviceOptions device_options = options.device;
  ServerOptions server_options = options.server;
  Status status = ApplyConfiguration(configuration, options.separator_size, &device_options,
                                     &server_options);
  if (!status.ok()) return status;
  std::string error;
  if (!MapServer::IsValidOptions(server_options, &error)) return Status::Error(error);
  if (!options.simulation.IsValid(&error)) return Status::Error(error);
  const VariableType type = graph.devices.front().pose_type();
  std::vector<std::vector<Step>> steps;
  for (int d = 0; d < num_devices; ++d) {
    steps.push_back(MakeSteps(graph.devices[d], poses_per_step));
    if (truth[d].new_pose_values.size() != steps[d].size()) {
      return Status::Error("the joint reference of device " + std::to_string(d) + " has " +
                           std::to_string(truth[d].new_pose_values.size()) +
                           " steps, its stream " + std::to_string(steps[d].size()));
    }
  }
  MapServer server(type, num_devices, server_options);
  for (const InterDeviceEdge& edge : graph.inter_device) {
    status = server.AddInterDeviceEdge(edge);
    if (!status.ok()) return status;
  }
  std::vector<std::unique_ptr<Device>> devices;
  std::vector<Device*> device_pointers;
  for (int d = 0; d < num_devices; ++d) {
    devices.push_back(std::make_unique<Device>(type, device_options));
    device_pointers.push_back(devices.back().get());
  }
  result->map = RunMapSimulation(steps, device_pointers, &server, options.simulation, progress);
  for (int d = 0; d < num_devices; ++d) {
    result->together.push_back(ComputeMetrics(result->map.devices[d], steps[d], truth[d]));
  }
  result->server_time_s = Statistic::Of(result->map.server_times_s);
  result->server_measured_s = Statistic::Of(result->map.server_measured_s);
  result->server_solve_s = Statistic::Of(result->map.server_solve_s);
  result->server_summary_s = Statistic::Of(result->map.server_summary_s);
  if (!alone) return Status::Ok();
  for (int d = 0; d < num_devices; ++d) {
    RunMetrics metrics;
    SimulationResult simulated;
    status = RunExperiment(type, steps[d], truth[d], configuration, options, {}, &metrics,
                           &simulated);
    if (!status.ok()) return status;
    result->alone.push_back(std::move(metrics));
  }
  return Status::Ok();
}

}  // namespace csslam
