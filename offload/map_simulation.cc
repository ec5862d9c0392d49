#include "offload/map_simulation.h"

#include <algorithm>
#include <chrono>
#include <deque>
#include <optional>
#include <limits>
#include <memory>
#include <utility>

#include <glog/logging.h>

#include "offload/channel.h"
#include "offload/device_step.h"

namespace csslam {

MapSimulationResult RunMapSimulation(const std::vector<std::vector<Step>>& steps,
                                     const std::vector<Device*>& devices, MapServer* server,
                                     const SimulationOptions& options,
                                     const std::function<void(int step, int total)>& progress) {
  std::string error;
  CHECK(options.IsValid(&error)) << error;
  CHECK_EQ(steps.size(), devices.size());
  CHECK(server != nullptr);
  CHECK_EQ(server->num_devices(), static_cast<int>(devices.size()));
  const int k_devices = static_cast<int>(devices.size());
  MapSimulationResult result;
  result.devices.resize(k_devices);
  DelayChannel<std::pair<int, StepMessage>> to_server(options.comm_lag_s);
  std::vector<std::unique_ptr<DelayChannel<SummaryMessage>>> to_device;
  for (int d = 0; d < k_devices; ++d) {
    to_device.push_back(std::make_unique<DelayChannel<SummaryMessage>>(options.comm_lag_s));
  }
  std::vector<std::unique_ptr<DelayChannel<LoopClosurePackage>>> packages_to_device;
  for (int d = 0; d < k_devices; ++d) {
    packages_to_device.push_back(
        std::make_unique<DelayChannel<LoopClosurePackage>>(options.comm_lag_s));
  }
  constexpr double kNever = std::numeric_limits<double>::infinity();
  double server_free_at = 0.0;
  double pending_since = 0.0;
  // +lc: the front end takes the steps in arrival order, one package at a time, from the
  // estimate of the last cycle that has ended (published then), as RunSimulation's.
  struct FrontItem {
    int device;
    StepMessage step;
    double arrival;
  };
  std::deque<FrontItem> front_queue;
  double front_free_at = 0.0;
  double publish_at = kNever;
  int total = 0;
  for (const std::vector<Step>& stream : steps) {
    total = std::max(total, static_cast<int>(stream.size()));
  }
  if (options.max_steps > 0) total = std::min(total, options.max_steps);
  for (int k = 0; k < total; ++k) {
    const double now = k * options.step_period_s;
    // 1. Every device's step goes up.
    for (int d = 0; d < k_devices; ++d) {
      if (k >= static_cast<int>(steps[d].size())) continue;
      to_server.Send({d, BeginDeviceStep(steps[d][k], devices[d])}, now);
    }
    // 2. The server's events up to `now`: at one instant arrivals first, then a finished
    // cycle's publication, then the front end's next package, then a cycle's start
    // (which takes every step that has arrived).
    while (true) {
      const double arrival = to_server.NextArrival().value_or(kNever);
      const double front = front_queue.empty()
                               ? kNever
                               : std::max(front_free_at, front_queue.front().arrival);
      const double cycle_start =
          server->HasPendingSteps() ? std::max(server_free_at, pending_since) : kNever;
      const double first = std::min({arrival, publish_at, front, cycle_start});
      if (first > now) break;
      if (arrival == first) {
        for (auto& [device, step] : to_server.Receive(arrival)) {
          if (!server->HasPendingSteps()) pending_since = arrival;
          const Status received = server->Receive(device, step);
          CHECK(received.ok()) << received.message();  // the devices' own streams
          if (server->early_loop_closure()) {
            front_queue.push_back(FrontItem{device, std::move(step), arrival});
          }
        }
        continue;
      }
      if (publish_at == first) {
        server->Publish();
        publish_at = kNever;
        continue;
      }
      if (front == first) {
        const auto wall_start = std::chrono::steady_clock::now();
        const FrontItem item = std::move(front_queue.front());
        front_queue.pop_front();
        std::optional<LoopClosurePackage> package =
            server->LoopClosurePackageFor(item.device, item.step);
        const double measured =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start)
                .count();
        front_free_at = front + (options.fixed_server_time ? 0.0 : measured);
        if (package.has_value()) {
          SimulationResult& device_result = result.devices[item.device];
          device_result.summary_floats_packages += package->CountFloats();
          ++device_result.packages_sent;
          device_result.package_times_s.push_back(measured);
          packages_to_device[item.device]->Send(std::move(*package), front_free_at);
        }
        continue;
      }
      const auto wall_start = std::chrono::steady_clock::now();
      MapCycleSummary cycle;
      std::vector<std::pair<int, SummaryMessage>> summaries =
          server->RunCycle(&cycle, /*publish=*/false);
      const double measured =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
      const double duration = options.fixed_server_time ? options.server_time_s : measured;
      result.server_times_s.push_back(duration);
      result.server_measured_s.push_back(measured);
      result.server_solve_s.push_back(cycle.solve_time_s);
      result.server_summary_s.push_back(cycle.summary_time_s);
      result.ties += cycle.ties;
      result.inter_device_edges += cycle.inter_device_edges;
      if (!cycle.error.empty()) ++result.summary_failures;
      server_free_at = cycle_start + duration;
      // Published when the solve ends (the threaded runtimes' share of the cycle); a
      // fixed time keeps the end, as RunSimulation.
      const double solve_share = options.fixed_server_time || !(measured > 0.0)
                                     ? 1.0
                                     : std::clamp(cycle.solve_time_s / measured, 0.0, 1.0);
      publish_at = cycle_start + solve_share * duration;
      for (auto& [device, summary] : summaries) {
        SimulationResult& device_result = result.devices[device];
        ++device_result.summaries_sent;
        device_result.summary_floats.push_back(summary.CountFloats());
        to_device[device]->Send(std::move(summary), server_free_at);
      }
    }
    // 3. What has reached each device by `now`, then its solve.
    for (int d = 0; d < k_devices; ++d) {
      if (k >= static_cast<int>(steps[d].size())) continue;
      DeviceInbox inbox;
      inbox.summaries = to_device[d]->Receive(now);
      inbox.packages = packages_to_device[d]->Receive(now);
      DeviceStepOutcome outcome = FinishDeviceStep(steps[d][k], inbox, devices[d]);
      StepRecord record;
      record.time_s = now;
      record.summaries_applied_before = outcome.summaries_applied;
      record.answer = std::move(outcome.answer);
      SimulationResult& device_result = result.devices[d];
      device_result.max_device_bytes =
          std::max(device_result.max_device_bytes, devices[d]->EstimatorBytes());
      device_result.steps.push_back(std::move(record));
    }
    if (progress) progress(k, total);
  }
  for (int d = 0; d < k_devices; ++d) {
    SimulationResult& device_result = result.devices[d];
    CollectFinalState(*devices[d], nullptr, &device_result);
    device_result.server_times_s = result.server_times_s;
    device_result.server_measured_s = result.server_measured_s;
    device_result.server_estimate = server->DeviceEstimate(d);
  }
  return result;
}

}  // namespace csslam
