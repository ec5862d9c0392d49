#ifndef CSSLAM_OFFLOAD_CONFIGURATION_H_
#define CSSLAM_OFFLOAD_CONFIGURATION_H_

#include <optional>
#include <string>

#include "base/status.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {

// A configuration name of docs/concepts.md: `fixed-lag`, `baseline`, `temporal`, `spatial`,
// the last two optionally followed by `+s` (`+s:gp`, `+s:clt`) and/or `+lc`.
struct Configuration {
  std::string name;
  bool uses_server = true;
  DeviceOptions::Mode device_mode = DeviceOptions::Mode::kMarginal;
  SeparatorPolicy policy = SeparatorPolicy::kTemporal;
  SummaryMessage::Kind summary_kind = SummaryMessage::Kind::kMarginal;
  std::optional<SparsificationMethod> sparsification;  ///< +s (none: dense)
  bool early_loop_closure = false;
};

Status ParseConfiguration(const std::string& name, Configuration* configuration);

// Sets the server options a configuration determines (separator policy, summary kind,
// sparsification, early loop closure); the caller sets the rest.
void ApplyConfiguration(const Configuration& configuration, ServerOptions* options);
// A run's device and server options: what the configuration determines (the device's
// mode and the server's options above) and W (the device's window, the server's
// separators) set over the caller's other settings, then both checked.
Status ApplyConfiguration(const Configuration& configuration, int separator_size,
                          DeviceOptions* device, ServerOptions* server);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_CONFIGURATION_H_
