// libFuzzer target: the server's messages down, as a device takes them. Byte 0 picks
// the world (bit 0) and the device's mode (bit 1: baseline, else marginal); the rest
// is a sequence of ServerToDevice messages (fuzz/fuzz_world.h framing). A Ping stands
// for "the device ingests and solves its next step"; a summary or loop-closure package
// is decoded (net/codec.h) and applied (Device::ApplySummary / ApplyLoopClosure, which
// validate it). A garbled message must be refused, never crash, leak or hang.
#include <cstddef>
#include <cstdint>

#include <glog/logging.h>

#include "fuzz/fuzz_world.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  FLAGS_minloglevel = 2;  // the device's warning on every rejected summary
  for (int i = 0; i < csslam::kNumFuzzWorlds; ++i) csslam::GetFuzzWorld(i);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const int world = data[0] & 1;
  const csslam::DeviceOptions::Mode mode = (data[0] & 2) != 0
                                               ? csslam::DeviceOptions::Mode::kBaseline
                                               : csslam::DeviceOptions::Mode::kMarginal;
  csslam::DeviceHarness harness(world, mode);
  for (const auto& message :
       csslam::ParseDelimited<csslam::v1::ServerToDevice>(data + 1, size - 1, 64)) {
    if (message.has_ping()) {
      harness.NextStep(nullptr);
    } else {
      harness.Apply(message);
    }
  }
  harness.Finish();
  return 0;
}
