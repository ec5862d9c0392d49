#include "fuzz/fuzz_world.h"

#include <google/protobuf/io/zero_copy_stream_impl_lite.h>

#include <glog/logging.h>

#include "datasets/synthetic.h"
#include "datasets/vio_generator.h"
#include "net/codec.h"
#include "offload/configuration.h"
#include "offload/device_step.h"

namespace csslam {
namespace {

constexpr int kPosesPerStep = 4;
constexpr int kStepsPerCycle = 2;  // server: a cycle every this many accepted steps
constexpr int kMaxStepsPerSession = 16;  // bounds one input's server time

FuzzWorld MakeWorld(int index) {
  FuzzWorld world;
  PoseGraph graph;
  if (index == 0) {
    ManhattanOptions options;
    options.poses = 24;
    options.seed = 5;
    options.grid_size = 3;  // revisits: loop closures into the history
    graph = GenerateManhattan(options);
  } else {
    VioOptions options;
    options.seed = 2;
    options.num_keyframes = 16;
    options.observation = VioOptions::Observation::kPixel;
    options.floor_size_x = 8.0;
    options.floor_size_y = 4.0;
    options.rooms_x = 2;
    options.rooms_y = 1;
    options.keyframe_spacing = 0.8;
    options.landmark_density = 1.0;
    options.floor_density = 0.0;
    options.ceiling_density = 0.0;
    options.max_observations_per_keyframe = 6;
    const Status status = GenerateVio(options, &graph);
    CHECK(status.ok()) << status.message();
  }
  world.type = graph.pose_type();
  world.steps = MakeSteps(graph, kPosesPerStep);
  world.graph = std::move(graph);
  return world;
}

}  // namespace

const FuzzWorld& GetFuzzWorld(int index) {
  CHECK(index >= 0 && index < kNumFuzzWorlds);
  static const FuzzWorld* const worlds[kNumFuzzWorlds] = {new FuzzWorld(MakeWorld(0)),
                                                          new FuzzWorld(MakeWorld(1))};
  return *worlds[index];
}

DeviceOptions FuzzDeviceOptions(DeviceOptions::Mode mode) {
  DeviceOptions options;
  options.mode = mode;
  options.window_size = 6;
  options.iterations_per_step = 3;
  return options;
}

ServerOptions FuzzServerOptions(const std::string& name) {
  Configuration configuration;
  if (!ParseConfiguration(name, &configuration).ok() || !configuration.uses_server) {
    ParseConfiguration("temporal", &configuration);
  }
  ServerOptions options;
  ApplyConfiguration(configuration, &options);
  options.separator_size = 6;
  options.max_iterations = 3;
  return options;
}

void AppendDelimited(const google::protobuf::MessageLite& message, std::string* out) {
  google::protobuf::io::StringOutputStream stream(out);
  CHECK(google::protobuf::util::SerializeDelimitedToZeroCopyStream(message, &stream));
}

DeviceHarness::DeviceHarness(int world, DeviceOptions::Mode mode)
    : world_(GetFuzzWorld(world)), device_(world_.type, FuzzDeviceOptions(mode)) {}

bool DeviceHarness::NextStep(StepMessage* forwarded) {
  if (next_step_ >= static_cast<int>(world_.steps.size())) return false;
  // The step alone (the fuzzer's messages arrive between steps, through Apply).
  RunDeviceStep(
      world_.steps[next_step_++],
      [forwarded](StepMessage message) {
        if (forwarded != nullptr) *forwarded = std::move(message);
      },
      nullptr, &device_);
  applied_since_solve_ = false;
  return true;
}

bool DeviceHarness::Apply(const v1::ServerToDevice& message) {
  const CodecLimits limits;
  DeviceInbox inbox;
  if (message.has_summary()) {
    SummaryMessage summary;
    if (FromProto(message.summary().summary(), limits, &summary).ok()) {
      inbox.summaries.push_back(std::move(summary));
    }
  } else if (message.has_loop_closure()) {
    LoopClosurePackage package;
    if (FromProto(message.loop_closure(), limits, &package).ok()) {
      inbox.packages.push_back(std::move(package));
    }
  }
  DeviceStepOutcome outcome;
  ApplyInbox(inbox, &device_, &outcome);
  bool applied = false;
  for (const SummaryOutcome& o : outcome.summaries) applied = applied || o.applied;
  for (const SummaryOutcome& o : outcome.packages) applied = applied || o.applied;
  applied_since_solve_ = applied_since_solve_ || applied;
  return applied;
}

void DeviceHarness::Finish() {
  if (applied_since_solve_ && next_step_ > 0) device_.Solve(world_.steps[next_step_ - 1]);
  applied_since_solve_ = false;
}

bool ServerHarness::Start(VariableType type, const std::string& config) {
  type_ = type;
  server_ = std::make_unique<Server>(type, FuzzServerOptions(config));
  validator_ = std::make_unique<StepValidator>(type, StepLimits());
  return true;
}

bool ServerHarness::Handle(const v1::DeviceToServer& message) {
  if (message.has_hello()) {
    if (server_ != nullptr) return false;  // a second Hello
    VariableType type;
    if (!VariableTypeFromWire(message.hello().config().variable_type(), "hello", &type).ok() ||
        !IsPose(type)) {
      return false;
    }
    return Start(type, message.hello().config().config());
  }
  if (!message.has_step()) return true;
  if (server_ == nullptr) Start(VariableType::kPose2, "temporal+lc");
  const v1::Step& in = message.step();
  if (in.step() < next_expected_) return true;  // a resend
  if (in.step() > next_expected_ || next_expected_ >= kMaxStepsPerSession) return false;
  StepMessage step;
  if (!FromProto(in, CodecLimits(), &step).ok()) return false;
  if (!validator_->Check(step).ok()) return false;
  validator_->Accept(step);
  ++next_expected_;
  server_->OnStep(step);
  if (++since_cycle_ == kStepsPerCycle) Finish();
  return true;
}

void ServerHarness::Finish() {
  if (server_ == nullptr || !server_->HasPendingSteps()) return;
  server_->RunCycle();
  since_cycle_ = 0;
}

}  // namespace csslam
