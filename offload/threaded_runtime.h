#ifndef CSSLAM_OFFLOAD_THREADED_RUNTIME_H_
#define CSSLAM_OFFLOAD_THREADED_RUNTIME_H_

#include <functional>
#include <string>
#include <vector>

#include "datasets/step_stream.h"
#include "offload/device.h"
#include "offload/server.h"
#include "offload/simulation.h"

namespace csslam {

// The second runtime of docs/concepts.md ("Time model"): device and server on two threads
// with a real clock, as the paper ran it. Times are "virtual" seconds since the start
// on std::chrono::steady_clock: real seconds * realtime_factor, so a factor > 1 replays
// a stream faster than real time (lag and step period shrink with it, the server's
// compute does not: it looks realtime_factor times slower than in real time).
struct ThreadedRuntimeOptions {
  double step_period_s = 0.02;   ///< virtual seconds between steps
  double comm_lag_s = 0.01;      ///< each way, virtual seconds
  double realtime_factor = 1.0;  ///< virtual seconds per real second, > 0
  int max_steps = 0;             ///< 0: all steps

  bool IsValid(std::string* error) const;
};

// Drives `device` on the calling thread and `server` (unless null: fixed-lag, no
// server threads) on two threads of its own. The device
// thread, at each step time k·period: ingests step k, sends its message up, applies
// every summary and then every loop-closure package that has arrived, solves and
// records the step as RunSimulation does (StepRecord::time_s is the virtual time it
// ingested the step: k·period, or later when the device falls behind). The server's
// front-end thread passes each step to Server::OnStep at its arrival, even while a
// cycle runs (sending any loop-closure package down at once, built from the last
// finished cycle's estimate, as RunSimulation's front end does), and wakes the
// back-end thread, which runs one cycle on everything queued, records its measured
// wall time (real seconds) in server_times_s and sends the summary down at the
// virtual time the cycle ended.
// After the last step both channels are closed and the server threads are joined: the
// back end finishes the cycle it is in, if any, and integrates nothing more. The result's
// counters and server_estimate are read after the join. `progress` (may be empty)
// is called on the calling thread after every step. Not deterministic: results
// depend on the machine's timing (RunSimulation is the repeatable runtime).
SimulationResult RunThreaded(const std::vector<Step>& steps, Device* device,
                             Server* server, const ThreadedRuntimeOptions& options,
                             const std::function<void(int step, int total)>& progress);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_THREADED_RUNTIME_H_
