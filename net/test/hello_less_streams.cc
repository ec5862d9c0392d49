// A stranger that stalls a server (the process test net_process_stall): opens
// --streams streams to --server that never send a message, over --channels
// connections, and opens a new one whenever the server ends one, for --seconds.
// Prints how many it opened and how many the server ended. With --hello_bytes=N it
// sends one Hello of about N bytes instead and prints the server's answer.
//   hello_less_streams --server=127.0.0.1:PORT --streams=300 --seconds=30
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "net/proto/csslam.grpc.pb.h"

namespace {

using Stream = grpc::ClientAsyncReaderWriter<csslam::v1::DeviceToServer,
                                             csslam::v1::ServerToDevice>;

struct Call {
  grpc::ClientContext context;
  std::unique_ptr<Stream> stream;
  grpc::Status status;
  int slot = 0;
};

std::string Arg(int argc, char** argv, const std::string& name, const std::string& fallback) {
  const std::string prefix = "--" + name + "=";
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind(prefix, 0) == 0) return a.substr(prefix.size());
  }
  return fallback;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string server = Arg(argc, argv, "server", "");
  const int streams = std::atoi(Arg(argc, argv, "streams", "300").c_str());
  const int channels = std::atoi(Arg(argc, argv, "channels", "10").c_str());
  const double seconds = std::atof(Arg(argc, argv, "seconds", "30").c_str());
  if (server.empty() || streams < 1 || channels < 1 || !(seconds > 0.0)) {
    std::fprintf(stderr, "usage: hello_less_streams --server=HOST:PORT [--streams=N] "
                         "[--channels=N] [--seconds=S]\n");
    return 2;
  }
  // --hello_bytes=N: instead, one Hello carrying an N-byte token, then its answer.
  const long long hello_bytes = std::atoll(Arg(argc, argv, "hello_bytes", "0").c_str());
  if (hello_bytes > 0) {
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(-1);
    auto stub = csslam::v1::Offload::NewStub(
        grpc::CreateCustomChannel(server, grpc::InsecureChannelCredentials(), args));
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    auto stream = stub->Connect(&context);
    csslam::v1::DeviceToServer hello;
    hello.mutable_hello()->set_protocol_version(csslam::v1::PROTOCOL_VERSION_CURRENT);
    hello.mutable_hello()->set_device_id("big");
    hello.mutable_hello()->set_token(std::string(static_cast<std::size_t>(hello_bytes), 't'));
    stream->Write(hello);
    csslam::v1::ServerToDevice reply;
    const bool answered = stream->Read(&reply);
    const grpc::Status status = stream->Finish();
    std::printf("hello_less_streams: a Hello of %lld bytes: %s\n", hello_bytes,
                answered && reply.has_refusal() ? reply.refusal().reason().c_str()
                                                : status.error_message().c_str());
    return 0;
  }
  std::vector<std::unique_ptr<csslam::v1::Offload::Stub>> stubs;
  for (int c = 0; c < channels; ++c) {
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection each
    stubs.push_back(csslam::v1::Offload::NewStub(
        grpc::CreateCustomChannel(server, grpc::InsecureChannelCredentials(), args)));
  }
  grpc::CompletionQueue queue;
  long long opened = 0;
  long long ended = 0;
  // Tags: a Call* with the low bit 0 = started, 1 = finished.
  auto open = [&](int slot) {
    auto* call = new Call;
    call->slot = slot;
    call->stream = stubs[slot % channels]->AsyncConnect(&call->context, &queue,
                                                         reinterpret_cast<void*>(call));
    ++opened;
  };
  for (int i = 0; i < streams; ++i) open(i);
  const auto end = std::chrono::system_clock::now() +
                   std::chrono::duration_cast<std::chrono::system_clock::duration>(
                       std::chrono::duration<double>(seconds));
  while (std::chrono::system_clock::now() < end) {
    void* tag = nullptr;
    bool ok = false;
    const auto next = queue.AsyncNext(&tag, &ok, end);
    if (next != grpc::CompletionQueue::GOT_EVENT) continue;
    const auto bits = reinterpret_cast<std::uintptr_t>(tag);
    Call* call = reinterpret_cast<Call*>(bits & ~std::uintptr_t{1});
    if ((bits & 1) == 0) {
      // Started (or failed to start): wait for its end; send nothing.
      call->stream->Finish(&call->status, reinterpret_cast<void*>(bits | 1));
    } else {
      ++ended;
      const int slot = call->slot;
      delete call;
      open(slot);
    }
  }
  std::printf("hello_less_streams: opened %lld streams, the server ended %lld\n", opened, ended);
  std::fflush(stdout);
  std::_Exit(0);  // the open calls are abandoned with the process
}
