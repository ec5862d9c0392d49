// A temporal SE(2) device offline for a long while (its stream cut, its server alive, as
// when a proxy's health checks time out): the summary its session had queued when the
// stream died waits out the outage, while the device, without summaries, reaches its
// memory bound (DeviceOptions::max_variables, 4 W) and marginalizes its oldest poses
// locally, that summary's separators among them. Sent after the resume, the device
// refused it as "missing separator" (the fleet's loaded runs, bench/RESULTS.md "Fleet
// (issue 26)"). The session now holds what was queued for a temporal device before its
// resume until the device's resend is in, and sends it only if the newest held list
// still holds its separators (net/session.h, Session::Attach). A twin device given the
// same summary at the same step is the control: it refuses it.
#include <chrono>
#include <map>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "net/codec.h"
#include "net/session.h"
#include "offload/configuration.h"
#include "offload/device.h"
#include "offload/device_step.h"

namespace csslam {
namespace {

constexpr int kW = 20;
constexpr int kPosesPerStep = 5;
constexpr int kOutageStep = 20;  // the device's last step sent before the stream dies

struct Outage {
  int queued_summary_step = -1;    // the newest summary queued when the stream died
  bool queued_summary_held = false;  // the queued ones' separators all held at the resume
  std::map<std::string, int> reasons;  // the device's rejections, whole run
  std::map<std::string, int> twin_reasons;  // the control's, given the queued summary
  int applied_after = 0;  // summaries the device applied after the resume
  SessionStats stats;
};

// Steps 0 .. kOutageStep online (each step's summary applied at the next step), then
// `offline` steps without a stream, then the resume (Hello, the resend) and 10 steps
// online. `late`: from the resume on, what the session lets go at a step reaches the
// device at its next step, after that step's local marginalization (a real link: the
// device reads its inbox right after sending a step, before the server has answered it).
Outage RunOutage(int offline, bool late = false) {
  ManhattanOptions world;
  world.poses = (kOutageStep + offline + 12) * kPosesPerStep;
  world.seed = 5;
  world.grid_size = 6;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(world), kPosesPerStep);
  Configuration configuration;
  EXPECT_TRUE(ParseConfiguration("temporal", &configuration).ok());
  DeviceOptions device_options;
  ServerOptions server_options;
  server_options.max_iterations = 10;
  EXPECT_TRUE(ApplyConfiguration(configuration, kW, &device_options, &server_options).ok());
  Device device(VariableType::kPose2, device_options);
  Device twin(VariableType::kPose2, device_options);
  v1::LogHeader header;
  header.set_device_id("outage");
  header.mutable_config()->set_config("temporal");
  Session session(header, VariableType::kPose2, server_options, SessionOptions());
  Outage result;
  int generation = session.Attach(0);
  bool online = true;
  int last_summary = -1;  // the last the device received (Hello.last_summary_step)
  std::vector<StepMessage> buffered;  // taken offline, resent at the resume
  std::vector<SummaryMessage> queued;  // the control's
  DeviceInbox in_flight;  // late: let go at the step before, read at this one
  const int resume = kOutageStep + 1 + offline;
  const int end = resume + 10;
  const auto deadline = [] { return std::chrono::steady_clock::now() + std::chrono::seconds(20); };
  // Every summary of steps <= `through` that is queued for the device, once one is.
  const auto take = [&](int through) {
    DeviceInbox inbox;
    v1::ServerToDevice message;
    while ((inbox.summaries.empty() || inbox.summaries.back().server_step < through) &&
           session.PopOutbound(generation, deadline(), &message)) {
      if (!message.has_summary()) continue;
      SummaryMessage summary;
      EXPECT_TRUE(FromProto(message.summary().summary(), CodecLimits(), &summary).ok());
      last_summary = summary.server_step;
      inbox.summaries.push_back(std::move(summary));
    }
    return inbox;
  };
  for (int k = 0; k < end; ++k) {
    if (k == resume) {
      // What waited through the outage: the summaries of the last steps sent.
      const v1::HandOver waiting = session.Undelivered();
      result.queued_summary_held = true;
      for (const v1::ServerToDevice& m : waiting.messages()) {
        if (!m.has_summary()) continue;
        SummaryMessage summary;
        EXPECT_TRUE(FromProto(m.summary().summary(), CodecLimits(), &summary).ok());
        result.queued_summary_step = summary.server_step;
        for (const Key key : summary.separators) {
          result.queued_summary_held =
              result.queued_summary_held && device.problem().HasVariable(key);
        }
        queued.push_back(std::move(summary));
      }
      EXPECT_FALSE(queued.empty()) << "nothing queued through the outage";
      online = true;
      generation = session.Attach(k, last_summary);
      for (StepMessage& message : buffered) EXPECT_TRUE(session.Accept(std::move(message)).ok());
    }
    DeviceInbox received;  // what the device got at this step, for the twin
    const DeviceStepOutcome outcome = RunDeviceStep(
        steps[k],
        [&](StepMessage message) {
          if (online) {
            EXPECT_TRUE(session.Accept(std::move(message)).ok());
          } else {
            buffered.push_back(std::move(message));
          }
        },
        [&] {
          // The stream dies right after the step kOutageStep is sent.
          if (!online || k == 0 || k == kOutageStep) return DeviceInbox();
          // At the resume: the first summary of the resend's steps (or later), with
          // whatever the session lets go before it.
          received = take(k == resume ? resume - 1 : k - 1);
          if (late && k >= resume) std::swap(received, in_flight);
          return received;
        },
        &device);
    if (k >= resume) {
      for (const SummaryOutcome& summary : outcome.summaries) result.applied_after += summary.applied;
    }
    // The control: the same steps and summaries, and at the resume the queued summary
    // first, as the session sent it before.
    if (k < resume) {
      RunDeviceStep(steps[k], [](StepMessage) {}, [&] { return received; }, &twin);
    } else if (k == resume) {
      DeviceInbox inbox;
      inbox.summaries = queued;
      RunDeviceStep(steps[k], [](StepMessage) {}, [&] { return inbox; }, &twin);
    }
    if (k == kOutageStep) {
      // The stream is gone: wait until this step's summary is queued, unsent.
      const auto until = deadline();
      bool built = false;
      while (!built && std::chrono::steady_clock::now() < until) {
        const v1::HandOver waiting = session.Undelivered();
        for (const v1::ServerToDevice& m : waiting.messages()) {
          built = built || (m.has_summary() && m.summary().summary().server_step() == k);
        }
        if (!built) std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
      EXPECT_TRUE(built) << "no summary of step " << k;
      online = false;
    }
  }
  result.reasons = device.rejection_reasons();
  result.twin_reasons = twin.rejection_reasons();
  result.stats = session.stats();
  session.Stop();
  return result;
}

TEST(SessionOutageTest, ASummaryWhoseSeparatorsTheDeviceDroppedOfflineIsNotSent) {
  const Outage run = RunOutage(15);
  EXPECT_EQ(run.queued_summary_step, kOutageStep);
  EXPECT_FALSE(run.queued_summary_held) << "the device still holds its separators";
  EXPECT_GE(run.twin_reasons.count("missing separator"), 1u) << "the control took it";
  EXPECT_TRUE(run.reasons.empty()) << run.reasons.begin()->first;
  EXPECT_GE(run.stats.resume_outdated_summaries, 1);
  EXPECT_GE(run.applied_after, 5);
}

// A short outage: the queued summary's separators are still held, and it is sent.
TEST(SessionOutageTest, AfterAShortOutageTheQueuedSummaryIsSent) {
  const Outage run = RunOutage(2);
  EXPECT_EQ(run.queued_summary_step, kOutageStep);
  EXPECT_TRUE(run.queued_summary_held);
  EXPECT_TRUE(run.reasons.empty()) << run.reasons.begin()->first;
  EXPECT_EQ(run.stats.resume_outdated_summaries, 0);
  EXPECT_GE(run.applied_after, 5);
}

// The summaries a resume lets go reach the device a step later, when that step may have
// pushed its oldest poses out at its memory bound (4 W = 80 poses, 5 a step): the check
// counts those as gone (Session::DeviceHolds). Outages of 10-18 steps bring the device to
// its bound around the resume; nothing is refused, and summaries still go after it.
TEST(SessionOutageTest, ASummaryReadAStepLateIsNotRefusedAtTheMemoryBound) {
  for (int offline = 10; offline <= 18; ++offline) {
    const Outage run = RunOutage(offline, /*late=*/true);
    EXPECT_EQ(run.reasons.count("missing separator"), 0u) << offline << " steps offline";
    EXPECT_GE(run.applied_after, 4) << offline << " steps offline";
  }
}

}  // namespace
}  // namespace csslam
