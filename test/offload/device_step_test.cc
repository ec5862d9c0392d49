// RunDeviceStep, the one device step every runtime runs: the step's message goes to the
// server before anything is received, summaries are applied before packages (so a
// package an arriving summary covers is dropped, where applied alone it would be
// taken), and the answer is the step's own.

#include "offload/device_step.h"

#include <optional>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/synthetic.h"
#include "offload/server.h"

namespace csslam {
namespace {

class DeviceStepTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ManhattanOptions options;
    options.poses = 300;
    options.grid_size = 5;  // a small grid: loop closures early
    steps_ = MakeSteps(GenerateManhattan(options), 5);
    device_options_.window_size = 20;
    server_options_.separator_size = 20;
    server_options_.early_loop_closure = true;
  }
  std::vector<Step> steps_;
  DeviceOptions device_options_;
  ServerOptions server_options_;
};

TEST_F(DeviceStepTest, SendsBeforeReceivingAndAnswersTheStep) {
  Device device(VariableType::kPose2, device_options_);
  std::vector<std::string> order;
  int sent_step = -1;
  const DeviceStepOutcome outcome = RunDeviceStep(
      steps_[0],
      [&](StepMessage up) {
        order.push_back("send");
        sent_step = up.step;
      },
      [&]() {
        order.push_back("receive");
        return DeviceInbox();
      },
      &device);
  EXPECT_EQ(order, (std::vector<std::string>{"send", "receive"}));
  EXPECT_EQ(sent_step, steps_[0].index);
  EXPECT_EQ(outcome.answer.step, steps_[0].index);
  EXPECT_EQ(outcome.answer.new_poses.size(), steps_[0].new_poses.size());
  EXPECT_TRUE(outcome.summaries.empty());
  // Neither callback: the step alone.
  EXPECT_EQ(RunDeviceStep(steps_[1], nullptr, nullptr, &device).answer.step, steps_[1].index);
}

TEST_F(DeviceStepTest, SummariesBeforePackagesInOneInbox) {
  // Two devices fed alike; the server's first package and a later summary that covers
  // it reach both in one inbox, listed package first.
  Device ordered(VariableType::kPose2, device_options_);
  Device alone(VariableType::kPose2, device_options_);
  Server server(VariableType::kPose2, server_options_);
  std::optional<LoopClosurePackage> package;
  int k = 0;
  for (; k < static_cast<int>(steps_.size()) - 1; ++k) {
    const auto send = [&](StepMessage up) {
      std::optional<LoopClosurePackage> built = server.OnStep(up);
      if (!package && built) package = std::move(built);
    };
    RunDeviceStep(steps_[k], send, nullptr, &ordered);
    RunDeviceStep(steps_[k], nullptr, nullptr, &alone);
    if (package && k > package->step) break;
    // Cycles (their summaries not delivered) give the front end an estimate to build
    // packages from.
    if (k % 10 == 9) server.RunCycle();
  }
  ASSERT_TRUE(package.has_value()) << "no loop-closure package on this world";
  std::optional<SummaryMessage> summary = server.RunCycle();
  ASSERT_TRUE(summary.has_value());
  ASSERT_GE(summary->server_step, package->step);
  const Step& next = steps_[k + 1];
  const DeviceStepOutcome outcome = RunDeviceStep(
      next, nullptr, [&]() { return DeviceInbox{{*summary}, {*package}}; }, &ordered);
  ASSERT_EQ(outcome.summaries.size(), 1u);
  ASSERT_EQ(outcome.packages.size(), 1u);
  EXPECT_TRUE(outcome.summaries[0].applied) << outcome.summaries[0].reason;
  EXPECT_EQ(outcome.summaries_applied, 1);
  EXPECT_FALSE(outcome.packages[0].applied);
  EXPECT_EQ(outcome.packages[0].rejection, RejectionReason::kCovered);
  EXPECT_NE(outcome.packages[0].reason.find("covered"), std::string::npos)
      << outcome.packages[0].reason;
  // The control: the same package applied alone is taken.
  DeviceStepOutcome control;
  ApplyInbox(DeviceInbox{{}, {*package}}, &alone, &control);
  ASSERT_EQ(control.packages.size(), 1u);
  EXPECT_TRUE(control.packages[0].applied) << control.packages[0].reason;
}

}  // namespace
}  // namespace csslam
