#include "offload/perf_report.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <string>

#include "offload/device.h"
#include "offload/server.h"

namespace csslam {

Status RunPerfStream(VariableType type, const std::vector<Step>& steps,
                     const Configuration& configuration, const PerfStreamOptions& options,
                     PerfStreamResult* result) {
  *result = PerfStreamResult();
  DeviceOptions device_options = options.device;
  ServerOptions server_options = options.server;
  const Status configured = ApplyConfiguration(configuration, options.separator_size,
                                               &device_options, &server_options);
  if (!configured.ok()) return configured;
  std::string error;
  if (!options.simulation.IsValid(&error)) return Status::Error(error);
  Device device(type, device_options);
  std::unique_ptr<Server> server;
  if (configuration.uses_server) server = std::make_unique<Server>(type, server_options);
  const SimulationResult run =
      RunSimulation(steps, &device, server.get(), options.simulation, {});
  for (const StepRecord& record : run.steps) {
    result->device_solve_s.push_back(record.answer.solve_time_s);
    result->maintenance_s.push_back(record.answer.maintenance_time_s);
    result->window.push_back(record.answer.window);
    result->relinearization_s.push_back(record.answer.relinearization_time_s);
    if (record.answer.summary_apply_time_s > 0.0) {
      result->summary_apply_s.push_back(record.answer.summary_apply_time_s);
    }
  }
  result->server_cycle_s = run.server_measured_s;  // wall time, even with a fixed clock
  result->max_device_bytes = run.max_device_bytes;
  result->summaries_applied = run.summaries_applied;
  result->summaries_rejected = run.summaries_rejected;
  return Status::Ok();
}

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  std::sort(values.begin(), values.end());
  const double rank = std::ceil(q * static_cast<double>(values.size()));
  const size_t index = static_cast<size_t>(std::max(rank, 1.0)) - 1;
  return values[std::min(index, values.size() - 1)];
}

double Mean(const std::vector<double>& values) {
  if (values.empty()) return 0.0;
  return std::accumulate(values.begin(), values.end(), 0.0) /
         static_cast<double>(values.size());
}

StepTimeFigures SummarizeStepTimes(const std::vector<double>& step_s) {
  StepTimeFigures figures;
  figures.mean = Mean(step_s);
  figures.median = Quantile(step_s, 0.5);
  figures.p99 = Quantile(step_s, 0.99);
  figures.max = Quantile(step_s, 1.0);
  return figures;
}

}  // namespace csslam
