#ifndef CSSLAM_NET_OFFLOAD_SERVICE_INTERNAL_H_
#define CSSLAM_NET_OFFLOAD_SERVICE_INTERNAL_H_

// Helpers of OffloadService shared by its two source files (offload_service.cc, the
// sessions; offload_service_maps.cc, the shared maps). Not part of any interface.

#include <string>

#include <grpcpp/grpcpp.h>

#include "base/status.h"
#include "net/proto/csslam.grpc.pb.h"
#include "net/step_log.h"
#include "offload/server.h"

namespace csslam {
namespace service_internal {

// The device's configuration as server options; "" or what is wrong with it.
std::string ServerOptionsOf(const v1::DeviceConfig& config, VariableType* type,
                            ServerOptions* options);
// The configuration as one comparable text.
std::string ConfigKey(const v1::DeviceConfig& c);
// Cuts a step log's damaged end (`contents.tail_problem` non-empty) after copying the
// whole original to LOG.damaged (LOG.damaged.1, .2, ... when taken), durably: what
// follows a damaged record may still be worth a person's look.
Status CutDamagedTail(const std::string& log, const StepLogContents& contents);
// Writes a Refusal with `reason`, logs it (with the peer) and returns the status.
grpc::Status Refuse(grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
                    grpc::StatusCode code, const std::string& reason,
                    const std::string& peer = "");

}  // namespace service_internal
}  // namespace csslam

#endif  // CSSLAM_NET_OFFLOAD_SERVICE_INTERNAL_H_
