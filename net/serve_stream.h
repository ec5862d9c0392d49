#ifndef CSSLAM_NET_SERVE_STREAM_H_
#define CSSLAM_NET_SERVE_STREAM_H_

#include <atomic>
#include <chrono>
#include <string>
#include <thread>
#include <utility>

#include <glog/logging.h>
#include <grpcpp/grpcpp.h>

#include "net/codec.h"
#include "net/proto/csslam.grpc.pb.h"

namespace csslam {

// How a device's stream ended: `error` (a step refused, a second Hello; "" if none)
// or a goodbye (`bye`), else the stream died or the server ended it.
struct StreamEnd {
  std::string error;
  bool bye = false;
};

// Serves one admitted device's stream after its Welcome (OffloadService::Connect, for
// a Session or a shared map's member): a writer thread sends the target's messages
// down as they come due and a Ping when idle, and ends the stream when the device has
// been silent for `stream_timeout_s` (a Read cannot time out); this thread decodes the
// steps up and gives them to the target until a goodbye, an error or the stream's end.
// On a goodbye what is due by then still goes down (above all the last steps' Ack).
// `Target` has Status Accept(StepMessage), bool PopOutbound(int generation,
// steady_clock::time_point deadline, v1::ServerToDevice*) and bool stopped().
template <typename Target>
StreamEnd ServeStream(grpc::ServerContext* context,
                      grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream,
                      Target* target, int generation, const std::string& id,
                      double keepalive_s, double stream_timeout_s, const CodecLimits& limits) {
  using SteadyClock = std::chrono::steady_clock;
  const auto seconds = [](double s) {
    return std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(s));
  };
  std::atomic<bool> done{false};
  std::atomic<bool> goodbye{false};
  std::atomic<SteadyClock::rep> last_heard{SteadyClock::now().time_since_epoch().count()};
  std::thread writer([&] {
    auto last_write = SteadyClock::now();
    while (!done) {
      v1::ServerToDevice message;
      const auto now = SteadyClock::now();
      if (target->PopOutbound(generation, now + seconds(keepalive_s), &message)) {
        if (!stream->Write(message)) break;
        last_write = SteadyClock::now();
        continue;
      }
      if (target->stopped() || done) break;
      const SteadyClock::time_point heard{SteadyClock::duration(last_heard.load())};
      if (SteadyClock::now() - heard > seconds(stream_timeout_s)) {
        LOG(WARNING) << "server: device " << id << " silent for " << stream_timeout_s
                     << " s: ending its stream";
        break;
      }
      if (SteadyClock::now() - last_write >= seconds(keepalive_s)) {
        message.Clear();
        message.mutable_ping();
        if (!stream->Write(message)) break;
        last_write = SteadyClock::now();
      }
    }
    // A goodbye: what is due by then still goes down before the call ends, above all
    // the last steps' acknowledgement (the device counts them durable only from it;
    // ending on `done` mid-queue lost it now and then).
    if (goodbye) {
      v1::ServerToDevice rest;
      while (target->PopOutbound(generation, SteadyClock::now(), &rest) && stream->Write(rest)) {
      }
    }
    if (!done) context->TryCancel();  // ends the Read below if the writer ended first
  });

  StreamEnd end;
  v1::DeviceToServer message;
  while (stream->Read(&message)) {
    last_heard = SteadyClock::now().time_since_epoch().count();
    if (message.has_step()) {
      StepMessage step;
      Status status = FromProto(message.step(), limits, &step);
      if (status.ok()) status = target->Accept(std::move(step));
      if (!status.ok()) {
        end.error = status.message();
        break;
      }
    } else if (message.has_bye()) {
      end.bye = true;
      goodbye = true;  // before `done`, for the writer
      break;
    } else if (message.has_hello()) {
      end.error = "a second Hello on one stream";
      break;
    }
    // Ping, or a payload of a newer protocol: ignored.
  }
  done = true;
  // A dead stream: end the writer's Write at once. Otherwise (a goodbye, or a refusal
  // still to be written) the writer sees `done` within one keepalive period.
  if (end.error.empty() && !end.bye) context->TryCancel();
  writer.join();
  return end;
}

}  // namespace csslam

#endif  // CSSLAM_NET_SERVE_STREAM_H_
