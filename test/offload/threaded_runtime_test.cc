// The threaded runtime (device and server on two threads, real clock) and the channel
// it shares with the simulated runtime. Channel tests use explicit times, never sleeps;
// runtime tests assert outcomes only, never wall-clock durations (machines are noisy).

#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/channel.h"
#include "offload/metrics.h"
#include "offload/simulation.h"
#include "offload/threaded_runtime.h"

namespace csslam {
namespace {

TEST(DelayChannelTest, DeliversOnlyAfterTheLagInSendOrder) {
  DelayChannel<int> channel(0.5);
  EXPECT_FALSE(channel.NextArrival().has_value());
  channel.Send(1, 0.0);
  channel.Send(2, 0.0);
  channel.Send(3, 0.25);
  ASSERT_TRUE(channel.NextArrival().has_value());
  EXPECT_DOUBLE_EQ(*channel.NextArrival(), 0.5);
  EXPECT_TRUE(channel.Receive(0.49).empty());
  EXPECT_EQ(channel.Receive(0.5), (std::vector<int>{1, 2}));  // equal lag keeps order
  EXPECT_DOUBLE_EQ(*channel.NextArrival(), 0.75);
  EXPECT_TRUE(channel.Receive(0.74).empty());
  EXPECT_EQ(channel.Receive(10.0), (std::vector<int>{3}));
  EXPECT_FALSE(channel.NextArrival().has_value());
  EXPECT_TRUE(channel.Receive(20.0).empty());
}

TEST(DelayChannelTest, ZeroLagArrivesAtTheSameInstant) {
  // The causal order at one instant (docs/concepts.md, "Time model") needs this.
  DelayChannel<int> channel(0.0);
  channel.Send(7, 1.0);
  EXPECT_TRUE(channel.Receive(0.999).empty());
  EXPECT_EQ(channel.Receive(1.0), (std::vector<int>{7}));
}

TEST(DelayChannelTest, NeverOvertakesAMessageSentEarlier) {
  // A send time that goes backwards must not let the later message jump the queue.
  DelayChannel<std::string> channel(0.5);
  channel.Send("first", 1.0);
  channel.Send("second", 0.0);
  EXPECT_DOUBLE_EQ(*channel.NextArrival(), 1.5);
  EXPECT_TRUE(channel.Receive(1.0).empty());
  EXPECT_EQ(channel.Receive(1.5), (std::vector<std::string>{"first", "second"}));
}

TEST(DelayChannelTest, WaitsReturnAtOnceWhenTheirConditionHolds) {
  DelayChannel<int> channel(1.0);
  const auto past = std::chrono::steady_clock::now() - std::chrono::seconds(1);
  EXPECT_FALSE(channel.WaitForMessage(past));
  EXPECT_FALSE(channel.WaitForClose(past));
  channel.Send(1, 0.0);
  EXPECT_TRUE(channel.WaitForMessage(past));  // in flight, though not arrived
  EXPECT_FALSE(channel.closed());
  channel.Close();
  EXPECT_TRUE(channel.closed());
  EXPECT_TRUE(channel.WaitForClose(past));
  EXPECT_EQ(channel.Receive(1.0), (std::vector<int>{1}));  // closing drops nothing
}

TEST(DelayChannelTest, WakesAWaiterOnAnotherThread) {
  // Liveness only: the far deadline is never meant to be reached.
  DelayChannel<int> channel(0.0);
  const auto far = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  std::thread sender([&channel] { channel.Send(42, 0.0); });
  EXPECT_TRUE(channel.WaitForMessage(far));
  sender.join();
  std::thread closer([&channel] { channel.Close(); });
  EXPECT_TRUE(channel.WaitForClose(far));
  closer.join();
  EXPECT_EQ(channel.Receive(0.0), (std::vector<int>{42}));
}

TEST(ThreadedRuntimeOptionsTest, RejectsBadValues) {
  std::string error;
  ThreadedRuntimeOptions options;
  EXPECT_TRUE(options.IsValid(&error));
  options.realtime_factor = 0.0;
  EXPECT_FALSE(options.IsValid(&error));
  options = ThreadedRuntimeOptions();
  options.step_period_s = -1.0;
  EXPECT_FALSE(options.IsValid(&error));
  options = ThreadedRuntimeOptions();
  options.comm_lag_s = -0.01;
  EXPECT_FALSE(options.IsValid(&error));
  options = ThreadedRuntimeOptions();
  options.max_steps = -1;
  EXPECT_FALSE(options.IsValid(&error));
}

struct Scenario {
  PoseGraph graph;
  std::vector<Step> steps;
  PseudoGroundTruth truth;
};

Scenario MakeScenario() {
  Scenario s;
  ManhattanOptions options;
  // Long enough for the fixed-lag smoother to drift, with regular revisits (loop
  // closures into the history) that only the server can use.
  options.poses = 300;
  options.seed = 5;
  options.grid_size = 8;
  s.graph = GenerateManhattan(options);
  s.steps = MakeSteps(s.graph, 5);
  PseudoGroundTruthOptions truth_options;
  truth_options.poses_per_step = 5;
  EXPECT_TRUE(ComputePseudoGroundTruth(s.graph, truth_options, &s.truth).ok());
  return s;
}

DeviceOptions TemporalDevice() {
  DeviceOptions options;
  options.mode = DeviceOptions::Mode::kMarginal;
  options.window_size = 20;
  // Room for a few seconds of summary delay before the device marginalizes a
  // separator away (which would make the next summary unusable): a loaded test
  // machine may slow the server thread a lot, and this test asserts no rejections.
  options.max_variables = 200;
  return options;
}

TEST(ThreadedRuntimeTest, TemporalAnswersEveryStepAndBeatsFixedLag) {
  const Scenario s = MakeScenario();
  const VariableType type = s.graph.pose_type();
  const int total = static_cast<int>(s.steps.size());

  DeviceOptions fixed_lag_options;
  fixed_lag_options.mode = DeviceOptions::Mode::kFixedLag;
  fixed_lag_options.window_size = 20;
  Device fixed_lag_device(type, fixed_lag_options);
  SimulationOptions simulation;
  const SimulationResult fixed_lag =
      RunSimulation(s.steps, &fixed_lag_device, nullptr, simulation, {});
  const RunMetrics fixed_lag_metrics = ComputeMetrics(fixed_lag, s.steps, s.truth);

  Device device(type, TemporalDevice());
  ServerOptions server_options;
  server_options.separator_size = 20;
  Server server(type, server_options);
  ThreadedRuntimeOptions options;
  options.realtime_factor = 10.0;  // 60 steps of 20 ms in about 0.12 s
  int progress_calls = 0;
  const SimulationResult result =
      RunThreaded(s.steps, &device, &server, options,
                  [&progress_calls](int, int) { ++progress_calls; });
  const RunMetrics metrics = ComputeMetrics(result, s.steps, s.truth);

  EXPECT_EQ(progress_calls, total);
  ASSERT_EQ(static_cast<int>(result.steps.size()), total);
  for (int k = 0; k < total; ++k) {
    EXPECT_EQ(result.steps[k].answer.step, s.steps[k].index) << k;
    EXPECT_EQ(result.steps[k].answer.new_poses.size(), s.steps[k].new_poses.size()) << k;
    // Steps are taken in order, never before their time.
    EXPECT_GE(result.steps[k].time_s, k * options.step_period_s) << k;
  }
  EXPECT_EQ(metrics.steps_answered, total);
  EXPECT_GT(result.summaries_sent, 0);
  EXPECT_GT(result.summaries_applied, 0);
  EXPECT_EQ(result.summaries_rejected, 0);
  EXPECT_TRUE(result.rejection_reasons.empty());
  EXPECT_LE(result.summaries_applied, result.summaries_sent);
  EXPECT_EQ(static_cast<int>(result.summary_floats.size()), result.summaries_sent);
  EXPECT_GE(result.server_times_s.size(), result.summary_floats.size());
  EXPECT_FALSE(result.server_estimate.empty());
  EXPECT_GT(result.max_device_bytes, 0);
  // Not 10x: in real time the device answers a step before the server's summary of
  // that step's loop closures can reach it, and that one-step latency dominates the
  // error here (about 0.35x fixed-lag on this data; the simulated runtime, over any
  // fixed server time up to 1 s, stays below 0.4x).
  EXPECT_LT(metrics.translation_error_m.mean, 0.6 * fixed_lag_metrics.translation_error_m.mean)
      << "threaded temporal " << metrics.translation_error_m.mean << " m, fixed-lag "
      << fixed_lag_metrics.translation_error_m.mean << " m";
}

TEST(ThreadedRuntimeTest, ForwardsEarlyLoopClosurePackages) {
  const Scenario s = MakeScenario();
  Device device(s.graph.pose_type(), TemporalDevice());
  ServerOptions server_options;
  server_options.separator_size = 20;
  server_options.early_loop_closure = true;
  Server server(s.graph.pose_type(), server_options);
  ThreadedRuntimeOptions options;
  options.realtime_factor = 10.0;
  const SimulationResult result = RunThreaded(s.steps, &device, &server, options, {});
  EXPECT_EQ(result.steps.size(), s.steps.size());
  EXPECT_GT(result.packages_sent, 0);
  EXPECT_GT(result.packages_applied, 0);  // not all overtaken by their summaries
  EXPECT_LE(result.packages_applied, result.packages_sent);
  EXPECT_GT(result.summary_floats_packages, 0);
  EXPECT_GT(result.summaries_applied, 0);
  EXPECT_EQ(result.summaries_rejected, 0);
}

TEST(ThreadedRuntimeTest, WithoutAServerItIsAFixedLagSmoother) {
  const Scenario s = MakeScenario();
  DeviceOptions device_options;
  device_options.mode = DeviceOptions::Mode::kFixedLag;
  device_options.window_size = 20;
  Device device(s.graph.pose_type(), device_options);
  ThreadedRuntimeOptions options;
  options.realtime_factor = 20.0;
  options.max_steps = 30;
  const SimulationResult result = RunThreaded(s.steps, &device, nullptr, options, {});
  EXPECT_EQ(result.steps.size(), 30u);
  EXPECT_EQ(result.summaries_sent, 0);
  EXPECT_EQ(result.summaries_applied, 0);
  EXPECT_EQ(result.summaries_rejected, 0);
  EXPECT_TRUE(result.server_times_s.empty());
  EXPECT_TRUE(result.server_estimate.empty());
  // Local marginalization bounds the window (max_variables: 2 * window).
  for (const StepRecord& record : result.steps) EXPECT_LE(record.answer.variables, 45);
}

}  // namespace
}  // namespace csslam
