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
// The answer to a Hello that could not be admitted (`problem` non-empty): a retryable
// UNAVAILABLE when `temporary` (no Refusal message: a device takes that as final), else
// a Refusal. `to` names what it was not admitted to in the log ("" or " to map NAME").
grpc::Status RefuseAdmission(
    grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
    const std::string& device_id, const std::string& problem, bool temporary,
    const std::string& to = "");
// Writes the Welcome; false when the stream is gone.
bool WriteWelcome(grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
                  bool resumed, int next_expected_step);
// Writes a Refusal with `reason`, logs it (with the peer) and returns the status.
grpc::Status Refuse(grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
                    grpc::StatusCode code, const std::string& reason,
                    const std::string& peer = "");

}  // namespace service_internal
}  // namespace csslam

#endif  // CSSLAM_NET_OFFLOAD_SERVICE_INTERNAL_H_
