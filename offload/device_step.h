#ifndef CSSLAM_OFFLOAD_DEVICE_STEP_H_
#define CSSLAM_OFFLOAD_DEVICE_STEP_H_

#include <functional>
#include <vector>

#include "datasets/step_stream.h"
#include "offload/device.h"
#include "offload/messages.h"

namespace csslam {

// What reached the device from the server since its last step, each kind in arrival
// order.
struct DeviceInbox {
  std::vector<SummaryMessage> summaries;
  std::vector<LoopClosurePackage> packages;
};

// What a step (or an inbox) did on the device: one outcome per inbox message, in the
// inbox's order.
struct DeviceStepOutcome {
  StepAnswer answer;
  std::vector<SummaryOutcome> summaries;
  std::vector<SummaryOutcome> packages;
  int summaries_applied = 0;
};

// Applies an inbox in the causal order: summaries first, then packages (a package a
// summary covers is then dropped as stale, one it does not cover is applied on top).
void ApplyInbox(const DeviceInbox& inbox, Device* device, DeviceStepOutcome* outcome);

// One device step in the order every runtime shares (the simulation, the threaded
// runtime, csslam_device, the benchmarks and the fuzzer):
//   1. the step's measurements join the window, and `send` (may be empty) gets the
//      message for the server before anything is received: the server may answer
//      within the step;
//   2. `receive` (may be empty) returns what has arrived by now, applied by ApplyInbox;
//   3. the step is solved and answered (Device::Solve, whose maintenance after the
//      answer is part of the step).
DeviceStepOutcome RunDeviceStep(const Step& step, const std::function<void(StepMessage)>& send,
                                const std::function<DeviceInbox()>& receive, Device* device);

// RunDeviceStep's two halves, for a runtime that steps several devices at one instant
// (a shared map: every device's step reaches the server before any device receives):
// BeginDeviceStep is 1. (it returns the message for the server), FinishDeviceStep 2.
// and 3. with the inbox given. RunDeviceStep is exactly Begin, send, receive, Finish.
StepMessage BeginDeviceStep(const Step& step, Device* device);
DeviceStepOutcome FinishDeviceStep(const Step& step, const DeviceInbox& inbox, Device* device);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_DEVICE_STEP_H_
