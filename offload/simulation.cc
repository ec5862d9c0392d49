#include "offload/simulation.h"

#include <algorithm>
#include <cmath>
#include <chrono>
#include <limits>
#include <optional>
#include <utility>

#include <glog/logging.h>

#include "offload/channel.h"

namespace csslam {

bool IsValidTiming(double step_period_s, double comm_lag_s, int max_steps,
                   std::string* error) {
  if (!(step_period_s > 0.0) || !std::isfinite(step_period_s)) {
    *error = "step_period_s must be finite and > 0";
    return false;
  }
  if (!(comm_lag_s >= 0.0) || !std::isfinite(comm_lag_s)) {
    *error = "comm_lag_s must be finite and >= 0";
    return false;
  }
  if (max_steps < 0) {
    *error = "max_steps must be >= 0";
    return false;
  }
  return true;
}

bool SimulationOptions::IsValid(std::string* error) const {
  if (!IsValidTiming(step_period_s, comm_lag_s, max_steps, error)) return false;
  if (fixed_server_time && !(server_time_s >= 0.0 && std::isfinite(server_time_s))) {
    *error = "a fixed server time must be finite and >= 0";
    return false;
  }
  return true;
}

void CollectFinalState(const Device& device, const Server* server,
                       SimulationResult* result) {
  result->summaries_applied = device.summaries_applied();
  result->packages_applied = device.packages_applied();
  result->summaries_rejected = device.summaries_rejected();
  result->rejection_reasons = device.rejection_reasons();
  if (server != nullptr) {
    for (const Key key : server->problem().Keys()) {
      result->server_estimate[key] = server->problem().Value(key);
    }
  }
}

SimulationResult RunSimulation(const std::vector<Step>& steps, Device* device,
                               Server* server, const SimulationOptions& options,
                               const std::function<void(int step, int total)>& progress) {
  std::string error;
  CHECK(options.IsValid(&error)) << error;
  SimulationResult result;
  // The link, one channel per direction (FIFO: equal lags keep order), the same
  // class the threaded runtime uses on its real clock.
  DelayChannel<StepMessage> to_server(options.comm_lag_s);
  DelayChannel<SummaryMessage> to_device(options.comm_lag_s);
  // Loop-closure packages leave at step arrival, summaries at cycle end: a channel
  // each keeps both in send order.
  DelayChannel<LoopClosurePackage> packages_to_device(options.comm_lag_s);
  double server_free_at = 0.0;
  double pending_since = 0.0;  // arrival of the oldest step the back end has not taken
  const int total = options.max_steps > 0
                        ? std::min<int>(options.max_steps, static_cast<int>(steps.size()))
                        : static_cast<int>(steps.size());
  for (int k = 0; k < total; ++k) {
    const double now = k * options.step_period_s;
    StepMessage up = device->AddStep(steps[k]);
    if (server != nullptr) to_server.Send(std::move(up), now);

    // Server events up to `now` in time order: a step reaching the front end (which
    // may answer at once with a loop-closure package) comes before a cycle starting
    // at the same instant; a cycle starts when the back end is free and has steps.
    while (server != nullptr) {
      const std::optional<double> arrival = to_server.NextArrival();
      const double cycle_start = server->HasPendingSteps()
                                     ? std::max(server_free_at, pending_since)
                                     : std::numeric_limits<double>::infinity();
      if (arrival.has_value() && *arrival <= now && *arrival <= cycle_start) {
        for (const StepMessage& step : to_server.Receive(*arrival)) {
          if (!server->HasPendingSteps()) pending_since = *arrival;
          std::optional<LoopClosurePackage> package = server->OnStep(step);
          if (package.has_value()) {
            result.summary_floats_packages += package->CountFloats();
            ++result.packages_sent;
            packages_to_device.Send(std::move(*package), *arrival);
          }
        }
        continue;
      }
      if (cycle_start > now) break;
      const auto wall_start = std::chrono::steady_clock::now();
      std::optional<SummaryMessage> summary = server->RunCycle();
      const double measured =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start)
              .count();
      const double duration = options.fixed_server_time ? options.server_time_s : measured;
      result.server_times_s.push_back(duration);
      result.server_measured_s.push_back(measured);
      server_free_at = cycle_start + duration;
      if (summary.has_value()) {
        ++result.summaries_sent;
        result.summary_floats.push_back(summary->CountFloats());
        to_device.Send(std::move(*summary), server_free_at);
      }
    }

    StepRecord record;
    record.time_s = now;
    // Summaries first: a package they cover is then dropped as stale, one they do
    // not cover is applied on top of them.
    for (const SummaryMessage& summary : to_device.Receive(now)) {
      if (device->ApplySummary(summary).applied) ++record.summaries_applied_before;
    }
    for (const LoopClosurePackage& package : packages_to_device.Receive(now)) {
      device->ApplyLoopClosure(package);
    }
    record.answer = device->Solve(steps[k]);
    if (std::find(options.snapshot_steps.begin(), options.snapshot_steps.end(), k) !=
        options.snapshot_steps.end()) {
      for (const Key key : device->problem().Keys()) {
        record.device_window[key] = device->problem().Value(key);
      }
      if (server != nullptr) {
        for (const Key key : server->problem().Keys()) {
          record.server_estimate[key] = server->problem().Value(key);
        }
      }
    }
    result.max_device_bytes = std::max(result.max_device_bytes, device->EstimatorBytes());
    result.steps.push_back(std::move(record));
    if (progress) progress(k, total);
  }
  CollectFinalState(*device, server, &result);
  return result;
}

}  // namespace csslam
