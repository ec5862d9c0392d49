#include "offload/simulation.h"

#include <algorithm>
#include <cmath>
#include <chrono>
#include <deque>
#include <limits>
#include <optional>
#include <utility>

#include <glog/logging.h>

#include "offload/channel.h"
#include "offload/device_step.h"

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
  // Loop-closure packages leave when the front end has built them, summaries at cycle
  // end: a channel each keeps both in send order.
  DelayChannel<LoopClosurePackage> packages_to_device(options.comm_lag_s);
  double server_free_at = 0.0;
  double pending_since = 0.0;  // arrival of the oldest step the back end has not taken
  // The front end is a server thread of its own: it takes the steps in arrival order,
  // one package at a time; with measured server time each costs its wall time.
  std::deque<std::pair<StepMessage, double>> front_queue;  // step, arrival
  double front_free_at = 0.0;
  // A cycle's estimate reaches the front end when the cycle ends, not when it starts.
  constexpr double kNever = std::numeric_limits<double>::infinity();
  double publish_at = kNever;
  const int total = options.max_steps > 0
                        ? std::min<int>(options.max_steps, static_cast<int>(steps.size()))
                        : static_cast<int>(steps.size());
  for (int k = 0; k < total; ++k) {
    const auto traced_step = options.trace.step_s.find(k);
    const double now = traced_step != options.trace.step_s.end() ? traced_step->second
                                                                 : k * options.step_period_s;
    // The step goes up, then the server's events up to `now`, then what has reached the
    // device by `now`.
    const auto send = [&](StepMessage up) {
      if (server != nullptr) to_server.Send(std::move(up), now);
    };
    const auto receive = [&]() {
      // Server events up to `now` in time order; at one instant a step's arrival comes
      // first, then a finished cycle's publication, then the front end's next package,
      // then a cycle's start (which takes every step that has arrived).
      while (server != nullptr) {
        const std::optional<double> next_arrival = to_server.NextArrival();
        const double arrival = next_arrival.value_or(kNever);
        const double front = front_queue.empty()
                                 ? kNever
                                 : std::max(front_free_at, front_queue.front().second);
        const double cycle_start =
            server->HasPendingSteps() ? std::max(server_free_at, pending_since) : kNever;
        const double first = std::min({arrival, publish_at, front, cycle_start});
        if (first > now) break;
        if (arrival == first) {
          for (StepMessage& step : to_server.Receive(arrival)) {
            if (!server->HasPendingSteps()) pending_since = arrival;
            server->Receive(step);
            front_queue.emplace_back(std::move(step), arrival);
          }
        } else if (publish_at == first) {
          server->Publish();
          publish_at = kNever;
        } else if (front == first) {
          const auto wall_start = std::chrono::steady_clock::now();
          const int package_step = front_queue.front().first.step;
          std::optional<LoopClosurePackage> package =
              server->LoopClosurePackageFor(front_queue.front().first);
          const double measured =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start)
                  .count();
          front_queue.pop_front();
          // A fixed server time models the back end alone (the paper's setting): the
          // front end's packages then cost nothing.
          // A traced time stands for a package the traced run built (and sent).
          const auto traced = options.trace.package_s.find(package_step);
          const bool use_trace = package.has_value() && traced != options.trace.package_s.end();
          const double duration = options.fixed_server_time ? 0.0
                                  : use_trace                ? traced->second
                                                             : measured;
          front_free_at = front + duration;
          if (package.has_value()) {
            result.summary_floats_packages += package->CountFloats();
            ++result.packages_sent;
            result.package_times_s.push_back(measured);
            packages_to_device.Send(std::move(*package), front_free_at);
          }
        } else {
          const auto wall_start = std::chrono::steady_clock::now();
          ServerCycleSummary cycle;
          std::optional<SummaryMessage> summary = server->RunCycle(&cycle, /*publish=*/false);
          const double measured =
              std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start)
                  .count();
          const double traced = options.trace.CycleTime(server->last_step());
          const double duration = options.fixed_server_time ? options.server_time_s
                                  : traced >= 0.0           ? traced
                                                            : measured;
          result.server_times_s.push_back(duration);
          result.server_measured_s.push_back(measured);
          server_free_at = cycle_start + duration;
          // The threaded runtimes publish when the solve ends, before the summary is
          // formed: the same share of the cycle here. A fixed time keeps the end
          // (repeatable: the share is a wall-time ratio).
          const double solve_share =
              options.fixed_server_time || !(measured > 0.0)
                  ? 1.0
                  : std::clamp(cycle.solve_time_s / measured, 0.0, 1.0);
          publish_at = cycle_start + solve_share * duration;
          if (summary.has_value()) {
            ++result.summaries_sent;
            result.summary_floats.push_back(summary->CountFloats());
            to_device.Send(std::move(*summary), server_free_at);
          }
        }
      }
      return DeviceInbox{to_device.Receive(now), packages_to_device.Receive(now)};
    };
    DeviceStepOutcome outcome = RunDeviceStep(steps[k], send, receive, device);
    StepRecord record;
    record.time_s = now;
    record.summaries_applied_before = outcome.summaries_applied;
    record.answer = std::move(outcome.answer);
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
