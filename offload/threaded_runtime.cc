#include "offload/threaded_runtime.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <optional>
#include <condition_variable>
#include <mutex>
#include <thread>
#include <utility>

#include <glog/logging.h>

#include "offload/channel.h"
#include "offload/device_step.h"

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;

// Virtual seconds since construction: real seconds * factor. Shared read-only by both
// threads, so both sides stamp messages on the same time base.
class VirtualClock {
 public:
  explicit VirtualClock(double factor) : start_(SteadyClock::now()), factor_(factor) {}

  double Now() const {
    return std::chrono::duration<double>(SteadyClock::now() - start_).count() * factor_;
  }
  // The real instant of virtual time `t`, rounded up so that Now() >= t once it has
  // passed (no busy loop on a rounding error).
  SteadyClock::time_point At(double t) const {
    return start_ + std::chrono::ceil<SteadyClock::duration>(
                        std::chrono::duration<double>(t / factor_));
  }

 private:
  const SteadyClock::time_point start_;
  const double factor_;
};

// What the server thread reports; written by it only, read after the join.
struct ServerThreadResult {
  std::vector<double> server_times_s;
  std::vector<std::int64_t> summary_floats;
  int summaries_sent = 0;
  int packages_sent = 0;
  std::vector<double> package_times_s;
  std::int64_t package_floats = 0;
};

// The link: one channel per direction and kind. Packages get their own down channel,
// as in RunSimulation, so each kind stays in send order.
struct Link {
  explicit Link(double lag_s) : to_server(lag_s), to_device(lag_s), packages(lag_s) {}
  void Close() {
    to_server.Close();
    to_device.Close();
    packages.Close();
  }
  DelayChannel<StepMessage> to_server;
  DelayChannel<SummaryMessage> to_device;
  DelayChannel<LoopClosurePackage> packages;
};

// A bound on every wait without a known wake-up time, so a missed notification can
// never hang the runtime (Close() notifies, this is only a safety net).
constexpr std::chrono::milliseconds kMaxIdleWait(100);

// Wakes the back end when the front end has queued steps, and stops it at shutdown.
struct BackEndSignal {
  std::mutex mutex;
  std::condition_variable ready;
  bool stop = false;
};

// The server's front end: takes each step at its arrival, hands it to the back end,
// and sends its loop-closure package (if any) down when built. Neither waits for a
// cycle, so a package is not held up by the back end, as in RunSimulation.
void FrontEndLoop(Server* server, Link* link, const VirtualClock& clock,
                  BackEndSignal* signal, ServerThreadResult* out) {
  DelayChannel<StepMessage>* up = &link->to_server;
  while (!up->closed()) {
    const std::optional<double> next = up->NextArrival();
    if (!next.has_value()) {
      up->WaitForMessage(SteadyClock::now() + kMaxIdleWait);
      continue;
    }
    // FIFO: nothing sent later can arrive before `next`, so sleep until then (woken
    // early only by shutdown).
    if (up->WaitForClose(clock.At(*next))) break;
    std::vector<StepMessage> arrived = up->Receive(clock.Now());
    if (arrived.empty()) continue;
    // The steps go to the back end before any package is built, so that a slow
    // package never holds a step back from the next cycle.
    for (const StepMessage& step : arrived) server->Receive(step);
    {
      std::lock_guard<std::mutex> lock(signal->mutex);
      signal->ready.notify_one();
    }
    for (const StepMessage& step : arrived) {
      const auto wall_start = SteadyClock::now();
      std::optional<LoopClosurePackage> package = server->LoopClosurePackageFor(step);
      if (package.has_value()) {
        out->package_times_s.push_back(
            std::chrono::duration<double>(SteadyClock::now() - wall_start).count());
        ++out->packages_sent;
        out->package_floats += package->CountFloats();
        link->packages.Send(std::move(*package), clock.Now());
      }
    }
  }
  std::lock_guard<std::mutex> lock(signal->mutex);
  signal->stop = true;
  signal->ready.notify_one();
}

// The server's back end: one cycle on whatever the front end has queued, its wall
// time recorded, its summary sent down when it ends.
void BackEndLoop(Server* server, Link* link, const VirtualClock& clock,
                 BackEndSignal* signal, ServerThreadResult* out) {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(signal->mutex);
      signal->ready.wait_for(lock, kMaxIdleWait,
                             [&] { return signal->stop || server->HasPendingSteps(); });
      if (signal->stop) break;
    }
    if (!server->HasPendingSteps()) continue;
    const auto wall_start = SteadyClock::now();
    std::optional<SummaryMessage> summary = server->RunCycle();
    out->server_times_s.push_back(
        std::chrono::duration<double>(SteadyClock::now() - wall_start).count());
    if (summary.has_value()) {
      ++out->summaries_sent;
      out->summary_floats.push_back(summary->CountFloats());
      link->to_device.Send(std::move(*summary), clock.Now());
    }
  }
}

// Closes the link and joins the server thread on every exit from RunThreaded
// (including an exception from `progress`), so a joinable std::thread is never
// destroyed and the server thread never outlives the objects it uses.
class ServerThreadGuard {
 public:
  ServerThreadGuard(Link* link, BackEndSignal* signal) : link_(link), signal_(signal) {}
  ~ServerThreadGuard() { Stop(); }
  ServerThreadGuard(const ServerThreadGuard&) = delete;
  ServerThreadGuard& operator=(const ServerThreadGuard&) = delete;

  void Start(std::thread front_end, std::thread back_end) {
    front_end_ = std::move(front_end);
    back_end_ = std::move(back_end);
  }
  void Stop() {
    link_->Close();
    {
      std::lock_guard<std::mutex> lock(signal_->mutex);
      signal_->stop = true;
      signal_->ready.notify_one();
    }
    if (front_end_.joinable()) front_end_.join();
    if (back_end_.joinable()) back_end_.join();
  }

 private:
  Link* link_;
  BackEndSignal* signal_;
  std::thread front_end_;
  std::thread back_end_;
};

}  // namespace

bool ThreadedRuntimeOptions::IsValid(std::string* error) const {
  if (!IsValidTiming(step_period_s, comm_lag_s, max_steps, error)) return false;
  if (!(realtime_factor > 0.0) || !std::isfinite(realtime_factor)) {
    *error = "realtime_factor must be finite and > 0";
    return false;
  }
  return true;
}

SimulationResult RunThreaded(const std::vector<Step>& steps, Device* device,
                             Server* server, const ThreadedRuntimeOptions& options,
                             const std::function<void(int step, int total)>& progress) {
  std::string error;
  CHECK(options.IsValid(&error)) << error;
  SimulationResult result;
  const int total = options.max_steps > 0
                        ? std::min<int>(options.max_steps, static_cast<int>(steps.size()))
                        : static_cast<int>(steps.size());
  Link link(options.comm_lag_s);
  ServerThreadResult server_result;
  const VirtualClock clock(options.realtime_factor);
  BackEndSignal signal;
  ServerThreadGuard guard(&link, &signal);
  // Each thread writes its own part of the result (packages: front end; cycles and
  // summaries: back end).
  ServerThreadResult front_result;
  if (server != nullptr) {
    guard.Start(std::thread(FrontEndLoop, server, &link, std::cref(clock), &signal,
                            &front_result),
                std::thread(BackEndLoop, server, &link, std::cref(clock), &signal,
                            &server_result));
  }

  for (int k = 0; k < total; ++k) {
    // Steps come at a fixed rate whatever the device does: if it falls behind, the
    // next step is already due and is taken at once.
    std::this_thread::sleep_until(clock.At(k * options.step_period_s));
    StepRecord record;
    record.time_s = clock.Now();
    DeviceStepOutcome outcome = RunDeviceStep(
        steps[k],
        [&](StepMessage up) {
          if (server != nullptr) link.to_server.Send(std::move(up), record.time_s);
        },
        [&]() {
          const double now = clock.Now();
          return DeviceInbox{link.to_device.Receive(now), link.packages.Receive(now)};
        },
        device);
    record.summaries_applied_before = outcome.summaries_applied;
    record.answer = std::move(outcome.answer);
    result.max_device_bytes = std::max(result.max_device_bytes, device->EstimatorBytes());
    result.steps.push_back(std::move(record));
    if (progress) progress(k, total);
  }
  guard.Stop();

  result.server_times_s = std::move(server_result.server_times_s);
  result.summary_floats = std::move(server_result.summary_floats);
  result.summaries_sent = server_result.summaries_sent;
  result.packages_sent = front_result.packages_sent;
  result.package_times_s = std::move(front_result.package_times_s);
  result.summary_floats_packages = front_result.package_floats;
  CollectFinalState(*device, server, &result);
  return result;
}

}  // namespace csslam
