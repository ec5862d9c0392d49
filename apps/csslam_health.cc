// csslam_health: asks a csslam_server's standard gRPC health service
// (grpc.health.v1.Health/Check, service "") whether it is SERVING: exit 0 if so, 1 if
// not (NOT_SERVING while it drains, unreachable, no answer within 1 s), 2 on bad usage.
//   csslam_health HOST:PORT          (or [IPV6]:PORT)
//   csslam_health PROXY_ADDR PROXY_PORT SERVER_ADDR SERVER_PORT
// The second form is how HAProxy's external-check calls its command (deploy/haproxy.cfg):
// HAProxy has no gRPC health check of its own, and passes an IPv6 server's address
// without brackets (::1), which are added here. No flags library: HAProxy's positional
// arguments are the interface.
#include <chrono>
#include <iostream>
#include <string>
#include <vector>

#include <google/protobuf/unknown_field_set.h>
#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include "net/host_port.h"

namespace {

constexpr char kUsage[] =
    "usage: csslam_health HOST:PORT   (an IPv6 host in brackets: [::1]:PORT)\n"
    "       csslam_health PROXY_ADDR PROXY_PORT SERVER_ADDR SERVER_PORT   (HAProxy external-check)\n"
    "exit 0: SERVING; 1: not serving or unreachable; 2: usage\n";
// grpc.health.v1.HealthCheckResponse.ServingStatus
constexpr std::uint64_t kServing = 1;

int Check(const std::string& address) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(1));
  grpc::CompletionQueue queue;
  // HealthCheckRequest{service: ""} serializes to no bytes.
  grpc::Slice empty;
  const grpc::ByteBuffer request(&empty, 1);
  std::unique_ptr<grpc::GenericClientAsyncResponseReader> call =
      stub.PrepareUnaryCall(&context, "/grpc.health.v1.Health/Check", request, &queue);
  call->StartCall();
  grpc::ByteBuffer response;
  grpc::Status status;
  call->Finish(&response, &status, reinterpret_cast<void*>(1));
  void* tag = nullptr;
  bool ok = false;
  if (!queue.Next(&tag, &ok) || !ok) {
    std::cerr << "csslam_health: " << address << ": no answer\n";
    return 1;
  }
  if (!status.ok()) {
    std::cerr << "csslam_health: " << address << ": " << status.error_message() << "\n";
    return 1;
  }
  std::vector<grpc::Slice> slices;
  response.Dump(&slices);
  std::string bytes;
  for (const grpc::Slice& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  // HealthCheckResponse{status = 1}: read with protobuf's own wire parser (no copy of
  // health.proto needed for one enum field).
  google::protobuf::UnknownFieldSet fields;
  std::uint64_t serving = 0;
  if (fields.ParseFromString(bytes)) {
    for (int i = 0; i < fields.field_count(); ++i) {
      const google::protobuf::UnknownField& f = fields.field(i);
      if (f.number() == 1 && f.type() == google::protobuf::UnknownField::TYPE_VARINT) {
        serving = f.varint();
      }
    }
  }
  if (serving != kServing) {
    std::cerr << "csslam_health: " << address << ": status " << serving << ", not SERVING\n";
    return 1;
  }
  return 0;
}

// The address to ask, from the command line: true, or false with why not in `problem`
// ("" : no usable form at all, the usage says it).
bool Target(int argc, char** argv, std::string* address, std::string* problem) {
  std::string host;
  int port = 0;
  if (argc == 2 && std::string(argv[1]).rfind("--", 0) != 0) {
    const csslam::Status parsed = csslam::ParseHostPort(argv[1], 1, &host, &port);
    if (!parsed.ok()) {
      *problem = parsed.message();
      return false;
    }
  } else if (argc == 5) {
    const std::string port_text = argv[4];
    if (port_text.empty() || port_text.size() > 5 ||
        port_text.find_first_not_of("0123456789") != std::string::npos ||
        std::stoi(port_text) < 1 || std::stoi(port_text) > 65535) {
      *problem = "server port '" + port_text.substr(0, 80) + "' is not a number in [1, 65535]";
      return false;
    }
    const csslam::Status parsed = csslam::ParseHostPort(
        csslam::JoinHostPort(argv[3], std::stoi(port_text)), 1, &host, &port);
    if (!parsed.ok()) {
      *problem = "server address: " + parsed.message();
      return false;
    }
  } else {
    return false;
  }
  *address = csslam::JoinHostPort(host, port);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::string address;
  std::string problem;
  if (Target(argc, argv, &address, &problem)) return Check(address);
  if (!problem.empty()) std::cerr << "csslam_health: " << problem << "\n";
  std::cerr << kUsage;
  return argc == 2 && std::string(argv[1]) == "--help" ? 0 : 2;
}
