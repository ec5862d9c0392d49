// libFuzzer target: a device's messages up, as the server takes them. The input is a
// sequence of DeviceToServer messages (fuzz/fuzz_world.h framing); each step is
// decoded (net/codec.h), checked by StepValidator, and only if valid given to a real
// Server, which runs a cycle every two steps. Whatever passes the validator must not
// crash, leak or hang the server.
#include <cstddef>
#include <cstdint>

#include <glog/logging.h>

#include "fuzz/fuzz_world.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  FLAGS_minloglevel = 2;  // the server's warnings on every refused cycle
  csslam::GetFuzzWorld(0);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  csslam::ServerHarness harness;
  for (const auto& message :
       csslam::ParseDelimited<csslam::v1::DeviceToServer>(data, size, 64)) {
    if (!harness.Handle(message)) break;
  }
  harness.Finish();
  return 0;
}
