// A downstream project of the installed csslam: find_package(csslam) and link the
// device library alone.
#include "offload/device.h"

int main() {
  csslam::Device device(csslam::VariableType::kPose2, csslam::DeviceOptions());
  return device.summaries_applied();
}
