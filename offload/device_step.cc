#include "offload/device_step.h"

#include <utility>

namespace csslam {

void ApplyInbox(const DeviceInbox& inbox, Device* device, DeviceStepOutcome* outcome) {
  for (const SummaryMessage& summary : inbox.summaries) {
    outcome->summaries.push_back(device->ApplySummary(summary));
    if (outcome->summaries.back().applied) ++outcome->summaries_applied;
  }
  for (const LoopClosurePackage& package : inbox.packages) {
    outcome->packages.push_back(device->ApplyLoopClosure(package));
  }
}

StepMessage BeginDeviceStep(const Step& step, Device* device) { return device->AddStep(step); }

DeviceStepOutcome FinishDeviceStep(const Step& step, const DeviceInbox& inbox, Device* device) {
  DeviceStepOutcome outcome;
  ApplyInbox(inbox, device, &outcome);
  outcome.answer = device->Solve(step);
  return outcome;
}

DeviceStepOutcome RunDeviceStep(const Step& step, const std::function<void(StepMessage)>& send,
                                const std::function<DeviceInbox()>& receive, Device* device) {
  StepMessage up = BeginDeviceStep(step, device);
  if (send) send(std::move(up));
  return FinishDeviceStep(step, receive ? receive() : DeviceInbox(), device);
}

}  // namespace csslam
