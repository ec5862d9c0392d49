#ifndef CSSLAM_FUZZ_FUZZ_WORLD_H_
#define CSSLAM_FUZZ_FUZZ_WORLD_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <memory>

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/util/delimited_message_util.h>

#include "datasets/step_stream.h"
#include "net/proto/csslam.pb.h"
#include "net/step_validator.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {

// What the fuzz targets (fuzz/*_fuzzer.cc) and their seed generator
// (fuzz/make_seed_corpus.cc) share: two tiny worlds, the device and server options they
// run with, and the framing of an input as a sequence of messages.

// World 0: SE(2) Manhattan, 24 poses in steps of 4. World 1: SE(3) keyframes in a
// small room observing wall landmarks in 3D and in pixels, 16 keyframes in steps of 4.
constexpr int kNumFuzzWorlds = 2;
struct FuzzWorld {
  VariableType type = VariableType::kPose2;
  PoseGraph graph;
  std::vector<Step> steps;
};
const FuzzWorld& GetFuzzWorld(int index);  // built once, on first use

// A small window (so that summaries matter after a few steps) and few iterations.
DeviceOptions FuzzDeviceOptions(DeviceOptions::Mode mode);
// The server of configuration `name` (offload/configuration.h; temporal when unknown),
// with W = 6 and few iterations.
ServerOptions FuzzServerOptions(const std::string& name);

// Inputs are messages in protobuf's delimited framing (a varint length, then the
// bytes), as google::protobuf::util::SerializeDelimitedToOstream writes them.
void AppendDelimited(const google::protobuf::MessageLite& message, std::string* out);
// Parses the messages of `data` in turn, at most `max_messages`; stops at the first
// that does not parse.
template <typename Message>
std::vector<Message> ParseDelimited(const std::uint8_t* data, std::size_t size,
                                    int max_messages) {
  std::vector<Message> messages;
  google::protobuf::io::CodedInputStream input(data, static_cast<int>(size));
  for (int i = 0; i < max_messages; ++i) {
    Message message;
    bool clean_eof = false;
    if (!google::protobuf::util::ParseDelimitedFromCodedStream(&message, &input,
                                                               &clean_eof)) {
      break;
    }
    messages.push_back(std::move(message));
  }
  return messages;
}

// The device side of server_to_device_fuzzer: a Device on a fuzz world, fed the
// world's steps one by one and whatever the server sends.
class DeviceHarness {
 public:
  // `mode`: kMarginal or kBaseline.
  DeviceHarness(int world, DeviceOptions::Mode mode);
  // Ingests and solves the world's next step; false when all have been. `forwarded`
  // (may be null) receives the message for the server.
  bool NextStep(StepMessage* forwarded);
  // Decodes a message down and applies it as the device link would; true if applied.
  bool Apply(const v1::ServerToDevice& message);
  // Solves the last step again if a summary or package came after it.
  void Finish();

  const Device& device() const { return device_; }

 private:
  const FuzzWorld& world_;
  Device device_;
  int next_step_ = 0;
  bool applied_since_solve_ = false;
};

// The server side of step_fuzzer: what the Session does with a device's messages,
// minus the threads: the Hello picks the session's type and configuration, steps
// must come in order (a resend is ignored, a gap ends the session), each is decoded,
// checked by StepValidator and only then given to the Server, which runs a cycle
// every few steps.
class ServerHarness {
 public:
  ServerHarness() = default;
  // Returns false when the session would end (refused Hello, a gap, a refused step).
  bool Handle(const v1::DeviceToServer& message);
  void Finish();  // a last cycle if steps wait

 private:
  bool Start(VariableType type, const std::string& config);
  VariableType type_ = VariableType::kPose2;
  std::unique_ptr<Server> server_;
  std::unique_ptr<StepValidator> validator_;
  int next_expected_ = 0;
  int since_cycle_ = 0;
};

}  // namespace csslam

#endif  // CSSLAM_FUZZ_FUZZ_WORLD_H_
