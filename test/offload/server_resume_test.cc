// A device that moves to another server (a failover: the new server restores its
// steps from the session's log) keeps having its summaries accepted: the new server
// rebuilds its record of what the device holds from the device's own held lists
// (Server::DeviceResumed), so that it neither sends a summary older than the one the
// device applied last ("stale") nor counts as held a spatial separator the device has
// dropped ("missing separator", which every later summary then inherited). The
// control runs the same failover without DeviceResumed and checks that it does hit
// those rejections, so that the first test can fail.

#include <algorithm>
#include <deque>
#include <limits>
#include <map>
#include <optional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "offload/configuration.h"
#include "offload/device.h"
#include "offload/device_step.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kLag = 3;           // a summary of server step s lands at device step s + 3
constexpr int kFailoverStep = 40;  // the device's Hello to the new server says next step 40
// The hand-over's: there the last summary the old server sent reloads separators that
// the first one it hands over keeps as held (at 40 it reloads none that matter, and a
// device that lost it takes the hand-over all the same).
constexpr int kHandOverStep = 45;
constexpr int kCatchUpLag = 20;    // SessionOptions::catch_up_lag_steps

struct Failover {
  int applied_before = 0;            // summaries applied from the first server
  int applied_after = 0;             // ... from the second
  int rejected_after = 0;            // summaries of the second server the device refused
  int first_after = -1;              // the device step that applied the second's first
  int handed_over = 0;               // the first's summaries the second sent (hand-over)
  int handed_over_applied = 0;       // ... and the device applied
  int lost = 0;                      // the first's summaries lost with its stream
  std::map<std::string, int> reasons;  // the device's rejection reasons, whole run
  std::vector<std::string> rejections;  // each: the device's step, the server, why
};

// One device on a Manhattan world with many revisits, `config` with W = 20 (the memory
// bound raised: a device at 4 W poses marginalizes its oldest locally, which no server
// models before the next held list; not what is tested here): server A
// for steps 0 .. failover_step - 1 (each step's summary landing kLag steps later), then
// A is gone: every summary it had made reaches the device with its next step (the old
// stream's messages all arrive before the Hello), and server B restores the steps A
// had logged (all of them), replaying them as a session does (a catch-up cycle that
// summarizes nothing, then the cycles within kCatchUpLag steps of the device, which
// do), and serves the device to the end. `resume`: what B is told.
enum class Resume {
  kNone,  // nothing (the control of the wait)
  kWait,  // where the device resumed: B waits for the held list after it
  // A hands over what it had not sent (its summaries still in flight, which then land
  // on their steps as if A had sent them) and B continues the record from the newest
  // of them (DeviceResumed with a known summary), summarizing from the failover's step on.
  kHandOver,
  // The same, but the device never got the last summary A had sent (lost with the
  // stream): the chain B is told of does not fit it (the control of the hand-over).
  kHandOverLost,
  // The same loss, and B sends the lost summary again first (A handed over what it
  // had sent; the device's Hello names the one before: net/session.h, Session::Attach).
  kHandOverResent,
};
Failover RunFailover(const std::string& config, Resume resume,
                     int failover_step = kFailoverStep) {
  ManhattanOptions world;
  world.poses = 450;
  world.seed = 3;
  world.grid_size = 5;
  world.loop_closure_probability = 0.4;
  const PoseGraph graph = GenerateManhattan(world);
  const std::vector<Step> steps = MakeSteps(graph, 5);
  Configuration configuration;
  EXPECT_TRUE(ParseConfiguration(config, &configuration).ok());
  DeviceOptions device_options;
  ServerOptions server_options;
  server_options.max_iterations = 10;
  EXPECT_TRUE(ApplyConfiguration(configuration, 20, &device_options, &server_options).ok());
  device_options.max_variables = 1000;
  Device device(VariableType::kPose2, device_options);

  std::vector<StepMessage> log;  // what the device sent: the session's log
  struct InFlight {
    int landing;  // the device step it lands at
    bool from_b;
    SummaryMessage summary;
  };
  std::deque<InFlight> in_flight;
  std::deque<std::pair<int, LoopClosurePackage>> packages;
  Failover result;
  bool failed_over = false;
  std::vector<SummaryMessage> lost;  // A's sent summaries the device never got

  auto server = std::make_unique<Server>(VariableType::kPose2, server_options);
  auto cycle = [&](Server* s, bool summarize) {
    const std::optional<SummaryMessage> summary = s->RunCycle(nullptr, true, summarize);
    if (summary.has_value()) {
      in_flight.push_back({summary->server_step + kLag, failed_over, *summary});
    }
  };
  for (int k = 0; k < static_cast<int>(steps.size()); ++k) {
    if (k == failover_step) {
      const bool hand_over = resume == Resume::kHandOver || resume == Resume::kHandOverLost ||
                             resume == Resume::kHandOverResent;
      // A is gone; its summaries all land now (worst case for B's record: the device's
      // held list of step k predates them), its packages too. A hand-over: they land
      // on their steps, B sending them.
      if (!hand_over) {
        for (InFlight& summary : in_flight) summary.landing = k;
      }
      for (auto& [landing, package] : packages) landing = k;
      server = std::make_unique<Server>(VariableType::kPose2, server_options);
      failed_over = true;
      if (resume == Resume::kWait) server->DeviceResumed(k);
      if (hand_over) {
        EXPECT_FALSE(in_flight.empty());
        Server::KnownSummary newest;
        newest.server_step = in_flight.back().summary.server_step;
        newest.separators = in_flight.back().summary.separators;
        result.handed_over = static_cast<int>(in_flight.size());
        if (resume == Resume::kHandOverResent) {
          // Before the handed-over ones, in the order A sent them.
          for (auto it = lost.rbegin(); it != lost.rend(); ++it) {
            in_flight.push_front({k, false, *it});
          }
        }
        server->DeviceResumed(k, newest);
        // The session's replay: the steps the handed-over summaries cover in one cycle
        // that summarizes nothing; the device's step k goes in the next.
        for (int j = 0; j < k; ++j) server->Receive(log[j]);
        server->RunCycle(nullptr, true, /*summarize=*/false);
      }
    }
    if (k == failover_step && resume != Resume::kHandOver &&
        resume != Resume::kHandOverLost && resume != Resume::kHandOverResent) {
      // The session's replay of the log: the steps more than kCatchUpLag behind the
      // device in a cycle without a summary, a chunk that ends kCatchUpLag behind (the
      // first a session summarizes), and the rest in the cycle that takes the device's
      // step k.
      const int unsummarized = k - kCatchUpLag - 5;
      for (int j = 0; j < unsummarized; ++j) server->Receive(log[j]);
      server->RunCycle(nullptr, true, /*summarize=*/false);
      for (int j = unsummarized; j <= k - kCatchUpLag; ++j) server->Receive(log[j]);
      cycle(server.get(), true);
      for (int j = k - kCatchUpLag + 1; j < k; ++j) server->Receive(log[j]);
    }
    std::vector<bool> from_b;  // of each summary in the inbox
    const DeviceStepOutcome outcome = RunDeviceStep(
        steps[k],
        [&](StepMessage message) {
          log.push_back(message);
          const std::optional<LoopClosurePackage> package = server->OnStep(message);
          if (package.has_value()) packages.emplace_back(message.step + kLag, *package);
        },
        [&] {
          DeviceInbox inbox;
          // In landing order (B's replay summaries may land with A's last ones).
          std::stable_sort(in_flight.begin(), in_flight.end(),
                           [](const InFlight& a, const InFlight& b) { return a.landing < b.landing; });
          while (!in_flight.empty() && in_flight.front().landing <= k) {
            if ((resume == Resume::kHandOverLost || resume == Resume::kHandOverResent) &&
                k == failover_step - 1) {
              lost.push_back(std::move(in_flight.front().summary));  // A's last sent,
              in_flight.pop_front();                                 // lost with its stream
              ++result.lost;
              continue;
            }
            from_b.push_back(in_flight.front().from_b);
            inbox.summaries.push_back(std::move(in_flight.front().summary));
            in_flight.pop_front();
          }
          while (!packages.empty() && packages.front().first <= k) {
            inbox.packages.push_back(std::move(packages.front().second));
            packages.pop_front();
          }
          return inbox;
        },
        &device);
    for (size_t i = 0; i < outcome.summaries.size(); ++i) {
      const bool applied = outcome.summaries[i].applied;
      if (!applied) {
        result.rejections.push_back("step " + std::to_string(k) + (from_b[i] ? " (B): " : " (A): ") +
                                    outcome.summaries[i].reason);
      }
      if (!from_b[i]) {
        (k < failover_step ? result.applied_before : result.handed_over_applied) += applied;
      } else {
        applied ? ++result.applied_after : ++result.rejected_after;
        if (applied && result.first_after < 0) result.first_after = k;
      }
    }
    cycle(server.get(), true);  // the back end: one cycle per step
  }
  result.reasons = device.rejection_reasons();
  return result;
}

class ServerResumeTest : public ::testing::TestWithParam<const char*> {};

TEST_P(ServerResumeTest, ARestoredSessionsSummariesAreAcceptedByTheDevice) {
  const Failover run = RunFailover(GetParam(), Resume::kWait);
  EXPECT_GE(run.applied_before, 20);
  // Every summary of the new server is taken: none stale, none missing a separator.
  EXPECT_EQ(run.rejected_after, 0);
  EXPECT_TRUE(run.reasons.empty());
  for (const std::string& rejection : run.rejections) ADD_FAILURE() << rejection;
  EXPECT_GE(run.applied_after, 40);  // 90 steps in all: nearly one summary per step
}

// The control: without DeviceResumed the new server's replay summarizes the logged
// steps (older than what the device applied: stale), models them as applied, and the
// spatial summaries after them count as held separators the device dropped.
TEST_P(ServerResumeTest, WithoutTheResumeTheSameFailoverIsRejected) {
  Failover run = RunFailover(GetParam(), Resume::kNone);
  EXPECT_GE(run.reasons["stale"], 1);
  EXPECT_GE(run.reasons["missing separator"], 1);
}

// A drained server's hand-over: the summaries it had not sent land on their steps (the
// next server sends them) and the next server continues its record from the newest of
// them (DeviceResumed with a known summary) instead of discarding them and waiting for
// the held list after the resume: every summary is taken, the handed-over ones
// included, and the new server's first lands kLag steps after the failover, as
// undisturbed (with the wait: kLag + 1 steps after it, the handed-over ones lost).
TEST_P(ServerResumeTest, AHandedOverChainIsContinuedAndAccepted) {
  const Failover run = RunFailover(GetParam(), Resume::kHandOver, kHandOverStep);
  EXPECT_EQ(run.handed_over, kLag);
  EXPECT_EQ(run.handed_over_applied, kLag);
  EXPECT_EQ(run.rejected_after, 0);
  EXPECT_TRUE(run.reasons.empty());
  for (const std::string& rejection : run.rejections) ADD_FAILURE() << rejection;
  EXPECT_EQ(run.first_after, kHandOverStep + kLag);
  EXPECT_GE(run.applied_after, 35);  // 45 steps after the failover
  const Failover wait = RunFailover(GetParam(), Resume::kWait, kHandOverStep);
  EXPECT_EQ(wait.first_after, kHandOverStep + kLag + 1);
}

// The control: the same hand-over to a device that lost the old server's last sent
// summary. The first summary handed over was built on that one being applied (its
// reloads held), and the device refuses it as missing a separator; so a session
// continues a chain only when the device's Hello names the summary it was built after
// (net/session.h, Session::Attach). The new server's own summaries are taken here all
// the same: its record rests on the device's held lists and on the newest summary in
// flight only.
TEST_P(ServerResumeTest, AHandedOverChainThatDoesNotFitIsRefused) {
  Failover run = RunFailover(GetParam(), Resume::kHandOverLost, kHandOverStep);
  EXPECT_EQ(run.lost, 1);
  EXPECT_GE(run.reasons["missing separator"], 1);
  EXPECT_LT(run.handed_over_applied, run.handed_over);
  EXPECT_EQ(run.rejected_after, 0);
}

// The same loss, and the next server sends the lost summary again before the chain it
// continues (the hand-over carries the last few sent summaries; the device's Hello
// names the one it got last): every summary is taken, the lost one included, and the
// new server's first lands where it does without the loss.
TEST_P(ServerResumeTest, AHandedOverChainAfterTheLostSummaryResentIsAccepted) {
  const Failover run = RunFailover(GetParam(), Resume::kHandOverResent, kHandOverStep);
  EXPECT_EQ(run.lost, 1);
  EXPECT_EQ(run.handed_over_applied, run.handed_over + run.lost);
  EXPECT_EQ(run.rejected_after, 0);
  EXPECT_TRUE(run.reasons.empty());
  for (const std::string& rejection : run.rejections) ADD_FAILURE() << rejection;
  EXPECT_EQ(run.first_after, kHandOverStep + kLag);
  EXPECT_GE(run.applied_after, 35);
}

INSTANTIATE_TEST_SUITE_P(Spatial, ServerResumeTest,
                         ::testing::Values("spatial", "spatial+s", "spatial+s+lc"),
                         [](const ::testing::TestParamInfo<const char*>& info) {
                           std::string name = info.param;
                           for (char& c : name) c = (c == '+') ? '_' : c;
                           return name;
                         });

// DeviceResumed's rule on its own (spatial): no summary before the held list of the
// step after the resume is integrated, a summary from it on, and a resume at step 0 (a
// device that has produced nothing) waits only for step 1; temporal SE(2) never waits.
TEST(ServerResumeRuleTest, NoSummaryBeforeTheStepAfterTheResume) {
  ManhattanOptions world;
  world.poses = 100;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(world), 5);
  DeviceOptions device_options;
  device_options.window_size = 5;
  Device device(VariableType::kPose2, device_options);
  ServerOptions options;
  options.separator_size = 5;
  options.policy = SeparatorPolicy::kSpatial;
  Server server(VariableType::kPose2, options);
  EXPECT_TRUE(server.DeviceResumed(6));  // the device will produce step 6 next
  for (int k = 0; k < 10; ++k) {
    server.Receive(device.AddStep(steps[k]));
    device.Solve(steps[k]);
    const std::optional<SummaryMessage> summary = server.RunCycle();
    EXPECT_EQ(summary.has_value(), k >= 7) << "step " << k;
  }
  Server fresh(VariableType::kPose2, options);
  EXPECT_TRUE(fresh.DeviceResumed(0));
  Device other(VariableType::kPose2, device_options);
  for (int k = 0; k < 3; ++k) {
    fresh.Receive(other.AddStep(steps[k]));
    EXPECT_EQ(fresh.RunCycle().has_value(), k >= 1) << "step " << k;
  }
  // Temporal SE(2): the W newest poses, which no drop takes, need no record: nothing
  // waits. On SE(3) (landmarks) a temporal summary waits as a spatial one.
  options.policy = SeparatorPolicy::kTemporal;
  Server temporal(VariableType::kPose2, options);
  EXPECT_FALSE(temporal.DeviceResumed(6));
  Device third(VariableType::kPose2, device_options);
  for (int k = 0; k < 3; ++k) {
    temporal.Receive(third.AddStep(steps[k]));
    EXPECT_TRUE(temporal.RunCycle().has_value()) << "step " << k;
  }
  Server pose3(VariableType::kPose3, options);
  EXPECT_TRUE(pose3.DeviceResumed(6));
  // The largest next step a Hello can say: no overflow, and no summary ever.
  options.policy = SeparatorPolicy::kSpatial;
  Server far(VariableType::kPose2, options);
  EXPECT_TRUE(far.DeviceResumed(std::numeric_limits<int>::max()));
  Device fourth(VariableType::kPose2, device_options);
  for (int k = 0; k < 3; ++k) {
    far.Receive(fourth.AddStep(steps[k]));
    EXPECT_FALSE(far.RunCycle().has_value()) << "step " << k;
  }
}

}  // namespace
}  // namespace csslam
