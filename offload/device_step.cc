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

DeviceStepOutcome RunDeviceStep(const Step& step, const std::function<void(StepMessage)>& send,
                                const std::function<DeviceInbox()>& receive, Device* device) {
  DeviceStepOutcome outcome;
  StepMessage up = device->AddStep(step);
  if (send) send(std::move(up));
  if (receive) ApplyInbox(receive(), device, &outcome);
  outcome.answer = device->Solve(step);
  return outcome;
}

}  // namespace csslam
