// Writes the seed corpora of the fuzz targets (README, "Fuzzing"):
//   make_seed_corpus OUT_DIR
// OUT_DIR/step_fuzzer/ and OUT_DIR/server_to_device_fuzzer/ get the messages of real
// device-server runs on the fuzz worlds (fuzz/fuzz_world.h), one file per world and
// configuration; OUT_DIR/g2o_reader_fuzzer/ gets the worlds as g2o text. The bundled
// data sets' snippets are added by hand (fuzz/corpus/README.md).
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>

#include <glog/logging.h>

#include "datasets/g2o_io.h"
#include "fuzz/fuzz_world.h"
#include "net/codec.h"
#include "offload/configuration.h"

namespace csslam {
namespace {

void Write(const std::filesystem::path& path, const std::string& bytes) {
  std::filesystem::create_directories(path.parent_path());
  std::ofstream out(path, std::ios::binary);
  out << bytes;
  CHECK(out.good()) << path;
  std::printf("%s: %zu bytes\n", path.c_str(), bytes.size());
}

// One run of world `world` under configuration `config`: the messages up (a Hello,
// then every step) and down (a Ping before each step, the packages and summaries in
// the order the device applied them).
void Record(int world, const std::string& config, const std::filesystem::path& out) {
  Configuration configuration;
  CHECK(ParseConfiguration(config, &configuration).ok()) << config;
  const bool baseline = configuration.device_mode == DeviceOptions::Mode::kBaseline;
  DeviceHarness device(world, configuration.device_mode);
  Server server(GetFuzzWorld(world).type, FuzzServerOptions(config));
  StepValidator validator(GetFuzzWorld(world).type, StepLimits());

  std::string up, down(1, static_cast<char>(world | (baseline ? 2 : 0)));
  v1::DeviceToServer hello;
  hello.mutable_hello()->set_protocol_version(v1::PROTOCOL_VERSION_CURRENT);
  hello.mutable_hello()->set_device_id("fuzz");
  hello.mutable_hello()->mutable_config()->set_config(config);
  hello.mutable_hello()->mutable_config()->set_variable_type(
      static_cast<int>(GetFuzzWorld(world).type));
  AppendDelimited(hello, &up);
  int summaries = 0, packages = 0;
  v1::ServerToDevice ping;
  ping.mutable_ping();
  StepMessage step;
  for (int k = 0; device.NextStep(&step); ++k) {
    AppendDelimited(ping, &down);
    v1::DeviceToServer message;
    ToProto(step, message.mutable_step());
    AppendDelimited(message, &up);
    const Status valid = validator.Check(step);  // seeds must reach the server
    CHECK(valid.ok()) << valid.message();
    validator.Accept(step);
    if (const std::optional<LoopClosurePackage> package = server.OnStep(step)) {
      v1::ServerToDevice lc;
      ToProto(*package, lc.mutable_loop_closure());
      AppendDelimited(lc, &down);
      packages += device.Apply(lc);
    }
    if (k % 2 == 1) {
      if (const std::optional<SummaryMessage> summary = server.RunCycle()) {
        v1::ServerToDevice s;
        ToProto(*summary, s.mutable_summary()->mutable_summary());
        AppendDelimited(s, &down);
        summaries += device.Apply(s);
      }
    }
  }
  std::string name = "w" + std::to_string(world) + "_" + config;
  for (char& c : name) {
    if (c == '+' || c == ':') c = '_';
  }
  Write(out / "step_fuzzer" / (name + ".bin"), up);
  Write(out / "server_to_device_fuzzer" / (name + ".bin"), down);
  std::printf("  %s: %d summaries and %d packages applied\n", name.c_str(), summaries,
              packages);
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  google::InitGoogleLogging(argv[0]);
  FLAGS_minloglevel = 2;
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_seed_corpus OUT_DIR\n");
    return 2;
  }
  const std::filesystem::path out(argv[1]);
  for (int world = 0; world < csslam::kNumFuzzWorlds; ++world) {
    for (const char* config :
         {"temporal", "temporal+s+lc", "spatial+lc", "spatial+s:clt", "baseline"}) {
      csslam::Record(world, config, out);
    }
    csslam::Write(out / "g2o_reader_fuzzer" / ("w" + std::to_string(world) + ".g2o"),
                  csslam::G2oToString(csslam::GetFuzzWorld(world).graph));
  }
  return 0;
}
