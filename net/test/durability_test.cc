// The server's durability: the write-ahead log (every step back, a torn or corrupt end
// found, reported and cut, appends resumed after it), the saved map (g2o + metadata,
// read back to the same step stream) and the service's recovery from both.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <future>
#include <memory>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <unistd.h>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "net/durable_file.h"
#include "net/offload_service.h"
#include "net/session.h"
#include "net/session_map.h"
#include "net/step_log.h"
#include "offload/device.h"

namespace csslam {
namespace {

using ::testing::HasSubstr;

class DurabilityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::filesystem::path(::testing::TempDir()) /
           ("durability_" + std::string(::testing::UnitTest::GetInstance()
                                            ->current_test_info()
                                            ->name()));
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
    ManhattanOptions options;
    options.poses = 120;
    options.grid_size = 5;
    options.loop_closure_probability = 0.3;
    steps_ = DeviceSteps(options, 5);
    header_.set_device_id("dev-1");
    header_.mutable_config()->set_config("temporal");
    header_.mutable_config()->set_variable_type(0);
    header_.mutable_config()->set_separator_size(20);
    header_.mutable_config()->set_server_iterations(5);
    header_.mutable_config()->set_server_function_tolerance(1e-8);
  }

  // The step messages a W = 20 device sends for `world`, `poses_per_step` poses a step.
  static std::vector<StepMessage> DeviceSteps(const ManhattanOptions& world,
                                              int poses_per_step) {
    DeviceOptions device_options;
    device_options.window_size = 20;
    Device device(VariableType::kPose2, device_options);
    std::vector<StepMessage> steps;
    for (const Step& step : MakeSteps(GenerateManhattan(world), poses_per_step)) {
      steps.push_back(device.AddStep(step));
      device.Solve(step);
    }
    return steps;
  }

  std::string LogFile() const { return (dir_ / "dev-1.wal").string(); }

  void WriteLog(int steps) {
    std::unique_ptr<StepLog> log;
    ASSERT_TRUE(StepLog::Create(LogFile(), header_, FsyncPolicy::kNever, &log).ok());
    for (int k = 0; k < steps; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
  }

  static void ExpectSameStep(const StepMessage& a, const StepMessage& b, bool values) {
    EXPECT_EQ(a.step, b.step);
    EXPECT_EQ(a.new_poses, b.new_poses);
    EXPECT_EQ(a.new_landmarks, b.new_landmarks);
    std::vector<Key> held_a = a.held, held_b = b.held;
    std::sort(held_a.begin(), held_a.end());
    std::sort(held_b.begin(), held_b.end());
    EXPECT_EQ(held_a, held_b);
    ASSERT_EQ(a.edges.size(), b.edges.size());
    std::vector<Edge> ea = a.edges, eb = b.edges;
    auto by_id = [](const Edge& x, const Edge& y) { return x.id < y.id; };
    std::sort(ea.begin(), ea.end(), by_id);
    std::sort(eb.begin(), eb.end(), by_id);
    for (size_t i = 0; i < ea.size(); ++i) {
      EXPECT_EQ(ea[i].id, eb[i].id);
      EXPECT_EQ(ea[i].from, eb[i].from);
      EXPECT_EQ(ea[i].to, eb[i].to);
      EXPECT_TRUE(ea[i].measurement.isApprox(eb[i].measurement, 1e-12));
      EXPECT_TRUE(ea[i].information.isApprox(eb[i].information, 1e-12));
    }
    if (values) {
      ASSERT_EQ(a.file_values.size(), b.file_values.size());
      for (size_t i = 0; i < a.file_values.size(); ++i) {
        EXPECT_EQ(a.file_values[i], b.file_values[i]);
      }
    }
  }

  // dev-1's Hello with the logs' configuration; with `resume`, resuming at `next_step`
  // holding steps from `oldest_step_held` on.
  v1::DeviceToServer DeviceHello(bool resume = false, int next_step = 0,
                                 int oldest_step_held = 0) const {
    v1::DeviceToServer hello;
    v1::Hello* h = hello.mutable_hello();
    h->set_protocol_version(v1::PROTOCOL_VERSION_CURRENT);
    h->set_device_id("dev-1");
    *h->mutable_config() = header_.config();
    if (resume) {
      h->set_resume(true);
      h->set_next_step(next_step);
      h->set_oldest_step_held(oldest_step_held);
    }
    return hello;
  }

  // A spatial session's server options and log header: a configuration whose record
  // decides what a summary carries, so its resumes may wait (temporal SE(2) does not).
  static ServerOptions SpatialServerOptions() {
    ServerOptions options;
    options.separator_size = 20;
    options.max_iterations = 5;
    options.policy = SeparatorPolicy::kSpatial;
    return options;
  }
  v1::LogHeader SpatialHeader() const {
    v1::LogHeader header = header_;
    header.mutable_config()->set_config("spatial");
    return header;
  }

  std::filesystem::path dir_;
  std::vector<StepMessage> steps_;
  v1::LogHeader header_;
};

TEST_F(DurabilityTest, LogReadsBackEveryStep) {
  WriteLog(static_cast<int>(steps_.size()));
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.header.device_id(), "dev-1");
  EXPECT_EQ(contents.header.config().config(), "temporal");
  EXPECT_EQ(contents.tail_problem, "");
  EXPECT_EQ(contents.valid_bytes, contents.file_bytes);
  ASSERT_EQ(contents.steps.size(), steps_.size());
  for (size_t k = 0; k < steps_.size(); ++k) ExpectSameStep(contents.steps[k], steps_[k], true);
}

TEST_F(DurabilityTest, TornTailAtEveryByteOfTheLastRecordIsCutAndAppendsResume) {
  WriteLog(10);
  StepLogContents nine;
  {
    std::unique_ptr<StepLog> log;
    ASSERT_TRUE(StepLog::Create(LogFile() + ".9", header_, FsyncPolicy::kNever, &log).ok());
    for (int k = 0; k < 9; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
    ASSERT_TRUE(ReadStepLog(LogFile() + ".9", CodecLimits(), &nine).ok());
  }
  const auto full = static_cast<std::int64_t>(std::filesystem::file_size(LogFile()));
  ASSERT_GT(full, nine.valid_bytes + 8);
  std::ifstream in(LogFile(), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // A crash may stop the write of record 10 anywhere.
  for (std::int64_t cut = nine.valid_bytes + 1; cut < full; cut += 7) {
    const std::string torn = LogFile() + ".torn";
    std::ofstream(torn, std::ios::binary | std::ios::trunc) << bytes.substr(0, cut);
    StepLogContents contents;
    ASSERT_TRUE(ReadStepLog(torn, CodecLimits(), &contents).ok()) << cut;
    EXPECT_EQ(contents.steps.size(), 9u) << cut;
    EXPECT_EQ(contents.valid_bytes, nine.valid_bytes) << cut;
    EXPECT_THAT(contents.tail_problem, HasSubstr("torn")) << cut;
    EXPECT_THAT(contents.tail_problem, HasSubstr("at byte " + std::to_string(nine.valid_bytes)));
  }
  // Cut, then appended to: the log reads whole again.
  const std::string torn = LogFile() + ".torn";
  std::ofstream(torn, std::ios::binary | std::ios::trunc) << bytes.substr(0, full - 3);
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(torn, CodecLimits(), &contents).ok());
  ASSERT_TRUE(TruncateStepLog(torn, contents.valid_bytes).ok());
  std::unique_ptr<StepLog> log;
  ASSERT_TRUE(StepLog::OpenForAppend(torn, contents.valid_bytes, FsyncPolicy::kAlways, &log).ok());
  for (int k = 9; k < 12; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
  log.reset();
  ASSERT_TRUE(ReadStepLog(torn, CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.tail_problem, "");
  ASSERT_EQ(contents.steps.size(), 12u);
  for (int k = 0; k < 12; ++k) ExpectSameStep(contents.steps[k], steps_[k], true);
}

TEST_F(DurabilityTest, CorruptRecordEndsTheLogWithAChecksumError) {
  WriteLog(6);
  StepLogContents good;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &good).ok());
  // Flip one byte in the payload of the last record.
  {
    std::fstream f(LogFile(), std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(good.file_bytes - 5);
    f.put('\x5a');
  }
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 5u);
  EXPECT_THAT(contents.tail_problem, HasSubstr("checksum mismatch"));
  EXPECT_THAT(contents.tail_problem, HasSubstr(LogFile() + " at byte "));

  // Not a log at all, and a log without its header: errors, not an empty session.
  std::ofstream(LogFile(), std::ios::binary | std::ios::trunc) << "VERTEX_SE2 0 0 0 0\n";
  EXPECT_THAT(ReadStepLog(LogFile(), CodecLimits(), &contents).message(),
              HasSubstr("not a csslam write-ahead log"));
  std::ofstream(LogFile(), std::ios::binary | std::ios::trunc) << "CSSLAMWL\x03";
  EXPECT_THAT(ReadStepLog(LogFile(), CodecLimits(), &contents).message(),
              HasSubstr("no header record"));
}

TEST_F(DurabilityTest, SavedMapLoadsAsTheSameStepStream) {
  PoseGraph estimate;
  for (const StepMessage& step : steps_) {
    for (size_t i = 0; i < step.new_poses.size(); ++i) {
      // Any values will do: the map keeps what it is given.
      estimate.vertices[step.new_poses[i]] =
          Vertex{VariableType::kPose2, step.file_values[i] + Eigen::Vector3d(0.5, -0.25, 0.1)};
    }
  }
  estimate.fixed.insert(0);
  ASSERT_TRUE(SaveSessionMap(dir_.string(), header_, steps_, estimate).ok());
  // The g2o file is a g2o file: every variable and edge, readable on its own.
  PoseGraph g2o;
  ASSERT_TRUE(ReadG2o((dir_ / "dev-1.g2o").string(), G2oReadOptions(), &g2o).ok());
  EXPECT_EQ(g2o.vertices.size(), estimate.vertices.size());
  size_t edges = 0;
  for (const StepMessage& step : steps_) edges += step.edges.size();
  EXPECT_EQ(g2o.edges.size(), edges);

  SessionMap map;
  const Status loaded = LoadSessionMap(dir_.string(), "dev-1", CodecLimits(), &map);
  ASSERT_TRUE(loaded.ok()) << loaded.message();
  EXPECT_EQ(map.header.config().config(), "temporal");
  EXPECT_EQ(map.header.config().separator_size(), 20);
  EXPECT_EQ(map.header.config().server_function_tolerance(), 1e-8);
  ASSERT_EQ(map.steps.size(), steps_.size());
  for (size_t k = 0; k < steps_.size(); ++k) {
    ExpectSameStep(map.steps[k], steps_[k], false);
    for (size_t i = 0; i < steps_[k].new_poses.size(); ++i) {
      EXPECT_EQ(map.steps[k].file_values[i], estimate.vertices.at(steps_[k].new_poses[i]).value);
    }
  }

  // A damaged metadata file is refused, naming file and line.
  const std::string meta = (dir_ / "dev-1.map").string();
  std::ifstream in(meta);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  const std::size_t step3 = text.find("step 3 ");
  std::string damaged = text;
  damaged.replace(step3, 6, "step 4");
  std::ofstream(meta, std::ios::trunc) << damaged;
  EXPECT_THAT(LoadSessionMap(dir_.string(), "dev-1", CodecLimits(), &map).message(),
              HasSubstr("dev-1.map:13: step 4 where step 3 belongs"));
  damaged = text;
  damaged.replace(damaged.find("separator_size 20"), 17, "separator_size 20x");
  std::ofstream(meta, std::ios::trunc) << damaged;
  EXPECT_THAT(LoadSessionMap(dir_.string(), "dev-1", CodecLimits(), &map).message(),
              HasSubstr("dev-1.map:6: 'separator_size 20x' has a malformed number"));
  damaged = text;
  damaged.replace(damaged.find("held=", step3), 5, "hold=");
  std::ofstream(meta, std::ios::trunc) << damaged;
  EXPECT_THAT(LoadSessionMap(dir_.string(), "dev-1", CodecLimits(), &map).message(),
              HasSubstr("dev-1.map:13: no held="));
}

TEST(IdRangesTest, RoundTripAndRefusals) {
  const std::vector<Key> ids = {-3, -2, 0, 1, 2, 3, 7, 9, 10};
  EXPECT_EQ(FormatIdRanges(ids), "-3--2,0-3,7,9-10");
  std::vector<Key> back;
  ASSERT_TRUE(ParseIdRanges(FormatIdRanges(ids), 100, &back).ok());
  EXPECT_EQ(back, ids);
  EXPECT_EQ(FormatIdRanges({}), "-");
  EXPECT_FALSE(ParseIdRanges("5-2", 100, &back).ok());
  EXPECT_FALSE(ParseIdRanges("1,x", 100, &back).ok());
  EXPECT_FALSE(ParseIdRanges("3,1", 100, &back).ok());
  EXPECT_THAT(ParseIdRanges("0-1000", 100, &back).message(), HasSubstr("more than 100 ids"));
  EXPECT_THAT(ParseIdRanges("-9223372036854775807-9223372036854775807", 100, &back).message(),
              HasSubstr("more than 100 ids"));
}

// The service restores a session from its log, cutting a torn end, and a device that
// reconnects is told to resend from the first step the log lacks.
TEST_F(DurabilityTest, ServiceRestoresSessionsFromTheirLogs) {
  WriteLog(12);
  {
    std::ofstream(LogFile(), std::ios::binary | std::ios::app) << std::string("\x40\x00\x00", 3);
  }
  // A log whose file name and header disagree is set aside, not restored.
  std::filesystem::copy_file(LogFile(), dir_ / "other.wal");
  OffloadServiceOptions options;
  options.wal_dir = dir_.string();
  options.fsync = FsyncPolicy::kNever;
  OffloadService service(options);
  RecoverySummary summary;
  ASSERT_TRUE(service.Recover("", &summary).ok());
  EXPECT_EQ(summary.sessions, 1);
  EXPECT_EQ(summary.steps, 12);
  EXPECT_EQ(summary.cut_tails, 1);
  EXPECT_EQ(summary.unreadable_logs, 1);
  EXPECT_TRUE(std::filesystem::exists(dir_ / "other.wal.unreadable"));
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.tail_problem, "");  // cut

  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);
  auto stub = v1::Offload::NewStub(
      grpc::CreateChannel("127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    auto stream = stub->Connect(&context);
    const v1::DeviceToServer hello = DeviceHello(true, 14, 10);
    ASSERT_TRUE(stream->Write(hello));
    v1::ServerToDevice reply;
    ASSERT_TRUE(stream->Read(&reply));
    ASSERT_TRUE(reply.has_welcome());
    EXPECT_TRUE(reply.welcome().resumed());
    EXPECT_EQ(reply.welcome().next_expected_step(), 12);
    // Steps 12 and 13 are logged and acknowledged durably.
    for (int k = 12; k < 14; ++k) {
      v1::DeviceToServer message;
      ToProto(steps_[k], message.mutable_step());
      ASSERT_TRUE(stream->Write(message));
    }
    int acked = -1;
    while (acked < 13 && stream->Read(&reply)) {
      if (reply.has_ack()) {
        EXPECT_TRUE(reply.ack().durable());
        acked = reply.ack().received_through();
      }
    }
    EXPECT_EQ(acked, 13);
    context.TryCancel();
    stream->Finish();
  }
  service.Shutdown();
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
  server->Wait();
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 14u);
  EXPECT_EQ(contents.tail_problem, "");
}

// A restored spatial session (its steps from a log) sends no summary before the device
// has resumed and sent the step after its Hello's next step (Server::DeviceResumed): one
// built on the logged held lists could be stale, or count as held what the device has
// dropped since. A resume also discards the summaries still queued.
TEST_F(DurabilityTest, ARestoredSessionSummarizesOnlyFromTheStepAfterTheResume) {
  const ServerOptions server_options = SpatialServerOptions();
  const v1::LogHeader header = SpatialHeader();
  Session session(header, VariableType::kPose2, server_options, SessionOptions());
  int restored = 0;
  ASSERT_TRUE(session.Restore({steps_.begin(), steps_.begin() + 15}, &restored).ok());
  EXPECT_EQ(restored, 15);
  // Long enough for the replay's cycle to end (it would have summarized step 14).
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int generation = session.Attach(18);  // the device will produce step 18 next
  for (int k = 15; k < 22; ++k) ASSERT_TRUE(session.Accept(steps_[k]).ok());
  std::vector<int> summaries;
  int acked = -1;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  v1::ServerToDevice message;
  while ((summaries.empty() || summaries.back() < 21) &&
         session.PopOutbound(generation, deadline, &message)) {
    if (message.has_summary()) summaries.push_back(message.summary().summary().server_step());
    if (message.has_ack()) acked = message.ack().received_through();
  }
  EXPECT_EQ(acked, 21);
  ASSERT_FALSE(summaries.empty());
  for (const int step : summaries) EXPECT_GE(step, 19) << "a summary before the resume's step";
  EXPECT_EQ(summaries.back(), 21);

  // Two more steps whose summaries stay queued (the stream is gone), then a reconnect
  // at step 24 with nothing to resend: they are discarded, and nothing is summarized
  // until step 25 comes.
  for (int k = 22; k < 24; ++k) ASSERT_TRUE(session.Accept(steps_[k]).ok());
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));
  const int again = session.Attach(24);
  EXPECT_GE(session.stats().resume_discarded_summaries, 1);
  int late = 0;
  acked = -1;
  while (session.PopOutbound(again, std::chrono::steady_clock::now() +
                                        std::chrono::milliseconds(300), &message)) {
    late += message.has_summary();
    if (message.has_ack()) acked = message.ack().received_through();
  }
  EXPECT_EQ(late, 0);
  EXPECT_EQ(acked, 23);  // acks are kept
  session.Stop();
}

// A restored history is replayed in
// one cycle, solved once over all its steps and the device's resend after its Hello,
// not in catch-up chunks, and the device gets that cycle's summary at once (temporal
// SE(2): no resume wait).
// The hand-over after a failover: a cycle per chunk, each as costly as a whole
// replay's, was most of the time a resumed device went without a summary
// (bench/RESULTS.md, "Fleet (issue 26)", round 4).
TEST_F(DurabilityTest, ARestoredHistoryIsReplayedInOneCycleAndItsSummarySent) {
  ServerOptions server_options;
  server_options.separator_size = 20;
  server_options.max_iterations = 5;
  SessionOptions options;
  options.catch_up_lag_steps = 2;  // a replay of 18 steps would be six chunks
  options.catch_up_chunk_steps = 3;
  Session session(header_, VariableType::kPose2, server_options, options);
  int restored = 0;
  ASSERT_TRUE(session.Restore({steps_.begin(), steps_.begin() + 18}, &restored).ok());
  ASSERT_EQ(restored, 18);
  // The device took steps 18 and 19 since the log's last: it resends them right after
  // its Welcome, and they join the replay's cycle.
  const int generation = session.Attach(20);
  ASSERT_TRUE(session.Accept(steps_[18]).ok());
  ASSERT_TRUE(session.Accept(steps_[19]).ok());
  v1::ServerToDevice message;
  std::vector<int> summaries;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (summaries.empty() && session.PopOutbound(generation, deadline, &message)) {
    if (message.has_summary()) summaries.push_back(message.summary().summary().server_step());
  }
  ASSERT_EQ(summaries, std::vector<int>{19}) << "the replay's summary, of the resend's last step";
  const SessionStats stats = session.stats();
  EXPECT_EQ(stats.cycles, 1);
  EXPECT_EQ(stats.restore_cycle_steps, 20);
  EXPECT_EQ(stats.caught_up_steps, 0);
  EXPECT_GT(stats.restore_cycle_s, 0.0);
  EXPECT_EQ(stats.restored_steps, 18);
  session.Stop();
}

// With early loop closure, the package of the first step after a restored history waits
// for the replay's cycle: built before it, it would come from an empty graph, i.e. not
// at all, and the device would close that loop only at the next summary. The step is
// taken in either order, each made certain by the test's cycle hook: while the replay's
// cycle runs (held until the step is in), and after it has ended. The cycle that takes
// the step waits until the package is in: a package built while a cycle runs fails now
// and then ("the system is not positive definite", about 1 run in 10 here, either
// order; bench/RESULTS.md "Fleet (issue 26)", round 8), which is not what this tests.
TEST_F(DurabilityTest, TheFirstStepAfterARestoreGetsItsLoopClosurePackage) {
  ManhattanOptions world;
  world.poses = 3000;
  world.grid_size = 6;
  world.loop_closure_probability = 0.5;
  const std::vector<StepMessage> steps = DeviceSteps(world, 10);
  int k = -1;  // the first step from 250 on with an edge to a pose the device dropped
  for (int i = 250; i < static_cast<int>(steps.size()) && k < 0; ++i) {
    const std::set<Key> held(steps[i].held.begin(), steps[i].held.end());
    for (const Edge& edge : steps[i].edges) {
      if (held.count(edge.from) == 0 || held.count(edge.to) == 0) k = i;
    }
  }
  ASSERT_GE(k, 250) << "no loop closure in the test's world";
  ServerOptions server_options;
  server_options.separator_size = 20;
  server_options.early_loop_closure = true;
  v1::LogHeader header = header_;
  header.mutable_config()->set_config("temporal+lc");
  SessionOptions options;
  options.restore_resend_wait_s = 0.0;  // the replay starts at once, without step k
  for (const bool during : {true, false}) {
    SCOPED_TRACE(during ? "during the replay" : "after the replay");
    Session session(header, VariableType::kPose2, server_options, options);
    std::promise<void> replay_started, step_in, package_in;
    std::shared_future<void> step_accepted = step_in.get_future().share();
    std::shared_future<void> package_received = package_in.get_future().share();
    session.SetCycleHookForTesting([&, during, step_accepted, package_received](int last_step) {
      if (last_step == k - 1) {
        replay_started.set_value();
        if (during) step_accepted.wait();
      } else if (last_step == k) {
        package_received.wait_for(std::chrono::seconds(30));
      }
    });
    int restored = 0;
    ASSERT_TRUE(session.Restore({steps.begin(), steps.begin() + k}, &restored).ok());
    ASSERT_EQ(restored, k);
    const int generation = session.Attach(k);  // nothing to resend
    replay_started.get_future().wait();
    if (!during) {
      const auto done = std::chrono::steady_clock::now() + std::chrono::seconds(30);
      while (session.stats().cycles < 1 && std::chrono::steady_clock::now() < done) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
      ASSERT_EQ(session.stats().cycles, 1) << "the replay did not end";
    }
    ASSERT_TRUE(session.Accept(steps[k]).ok());
    if (during) {
      EXPECT_EQ(session.stats().cycles, 0) << "the replay ended first";
    }
    step_in.set_value();
    bool package = false;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    v1::ServerToDevice message;
    while (!package && session.PopOutbound(generation, deadline, &message)) {
      if (message.has_loop_closure()) {
        EXPECT_EQ(message.loop_closure().step(), k);
        package = true;
      }
    }
    package_in.set_value();
    const SessionStats stats = session.stats();
    EXPECT_TRUE(package) << "no loop-closure package for step " << k;
    EXPECT_EQ(stats.packages, 1);
    EXPECT_EQ(stats.restore_cycle_steps, k) << "step " << k << " joined the replay";
    session.Stop();
  }
}

// With a fixed server time (summary_hold_steps), steps that arrive together (during a
// long cycle, a resend on a reconnect to the same session) are summarized one by one while their summaries can
// still land on their steps: the device gets the summary of each step where it would
// have without the failover, not one of them all a step or more later.
TEST_F(DurabilityTest, WithAHoldAResentStepsSummariesLandOnTheirSteps) {
  ManhattanOptions world;
  world.poses = 3000;  // a replay long enough that both steps arrive during it
  world.grid_size = 6;
  const std::vector<StepMessage> steps = DeviceSteps(world, 10);
  ServerOptions server_options;
  server_options.separator_size = 20;
  SessionOptions options;
  options.summary_hold_steps = 3;
  options.restore_resend_wait_s = 0.0;  // the replay starts at once, without them
  Session session(header_, VariableType::kPose2, server_options, options);
  const int n = 250;
  int restored = 0;
  ASSERT_TRUE(session.Restore({steps.begin(), steps.begin() + n}, &restored).ok());
  ASSERT_EQ(restored, n);
  // Two steps arrive together while the replay runs (the resend right after a Hello
  // joins the replay's cycle itself: the test above).
  const int generation = session.Attach(n);
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(session.Accept(steps[n]).ok());
  ASSERT_TRUE(session.Accept(steps[n + 1]).ok());
  // Every cycle done: the replay's and those after it (no new one for 0.5 s).
  const auto done = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  int cycles = -1;
  auto stable_since = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() < done) {
    const int now_cycles = session.stats().cycles;
    if (now_cycles != cycles) {
      cycles = now_cycles;
      stable_since = std::chrono::steady_clock::now();
    } else if (cycles >= 3 &&
               std::chrono::steady_clock::now() - stable_since > std::chrono::milliseconds(500)) {
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  // Steps n + 2 and n + 3 release the summaries of steps up to n + 1.
  for (int k = n + 2; k < n + 4; ++k) ASSERT_TRUE(session.Accept(steps[k]).ok());
  std::vector<int> summaries;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  v1::ServerToDevice message;
  while ((summaries.empty() || summaries.back() < n + 1) &&
         session.PopOutbound(generation, deadline, &message)) {
    if (message.has_summary()) summaries.push_back(message.summary().summary().server_step());
  }
  // The replay's (it ends at step n - 2 or n - 1: the first whose summary can still
  // land on its step), then steps n and n + 1 each its own (before: one summary of
  // both, of step n + 1). The test's device runs without a server, at its memory bound
  // (4 W poses): the replay's summary, of a step before the resume, goes only if the
  // newest held list still holds its separators (Session::Attach), else it is counted.
  const SessionStats stats = session.stats();
  ASSERT_GE(summaries.size(), 2u);
  EXPECT_EQ(summaries.size() + stats.resume_outdated_summaries, 3u);
  if (summaries.size() == 3) {
    EXPECT_LE(summaries.front(), n - 1);
  }
  EXPECT_EQ(summaries[summaries.size() - 2], n);
  EXPECT_EQ(summaries.back(), n + 1);
  session.Stop();
}

// A drain's hand-over: what the old session had built and not sent (summaries held for
// the device's later steps) goes with the session (Undelivered), and the session that
// restores it sends it (Deliver) on the steps it was due, instead of the replay's own
// summaries of those steps: the device misses none of them, and the replay's cycle
// has until the first step they do not cover (bench/RESULTS.md, "Fleet (issue 26)",
// round 5).
TEST_F(DurabilityTest, AHandedOverSessionsUnsentSummariesAreSentByTheNextOnTheirSteps) {
  ServerOptions server_options;
  server_options.separator_size = 20;
  server_options.max_iterations = 5;
  SessionOptions options;
  options.summary_hold_steps = 3;
  const int n = 20;
  // The old server: n steps; what is due by the device's step n goes (the stream), the
  // summaries of steps n - 2 and n - 1 are held for steps n + 1 and n + 2.
  v1::HandOver undelivered;
  {
    Session old(header_, VariableType::kPose2, server_options, options);
    const int generation = old.Attach(0);
    for (int k = 0; k < n; ++k) {
      ASSERT_TRUE(old.Accept(steps_[k]).ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const auto done = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (old.stats().summaries == 0 || old.Undelivered().messages_size() == 0 ||
           old.Undelivered().messages(old.Undelivered().messages_size() - 1)
                   .summary().summary().server_step() != n - 1) {
      ASSERT_LT(std::chrono::steady_clock::now(), done) << "no summary of step " << n - 1;
      v1::ServerToDevice message;
      old.PopOutbound(generation, std::chrono::steady_clock::now() +
                                      std::chrono::milliseconds(50), &message);
    }
    v1::ServerToDevice message;
    while (old.PopOutbound(generation, std::chrono::steady_clock::now() +
                                           std::chrono::milliseconds(300), &message)) {
    }
    old.Halt();  // as a drain's hand-over: its cycle in progress done, not joined
    undelivered = old.Undelivered();
    old.Stop();
    EXPECT_EQ(old.Undelivered().SerializeAsString(), undelivered.SerializeAsString());
  }
  std::vector<int> held;
  for (const v1::ServerToDevice& m : undelivered.messages()) {
    EXPECT_FALSE(m.has_ack()) << "acks are not handed over";
    if (m.has_summary()) held.push_back(m.summary().summary().server_step());
  }
  ASSERT_FALSE(held.empty());
  EXPECT_GE(held.front(), n - 2) << "a summary that was due before the hand-over";
  EXPECT_EQ(held.back(), n - 1);

  // The next server: the n logged steps, what the old one left, the device's resume at
  // step n. Its replay does not summarize steps the old summaries cover.
  std::vector<std::string> sent;  // the summaries the next server sent, as on the wire
  const auto received = [&](bool deliver, std::vector<int>* summaries, SessionStats* stats) {
    Session next(header_, VariableType::kPose2, server_options, options);
    int restored = 0;
    ASSERT_TRUE(next.Restore({steps_.begin(), steps_.begin() + n}, &restored).ok());
    if (deliver) next.Deliver(undelivered);
    const int generation = next.Attach(n);
    v1::ServerToDevice message;
    // Before step n + 1 is in, nothing held for it or later goes.
    while (next.PopOutbound(generation, std::chrono::steady_clock::now() +
                                            std::chrono::milliseconds(800), &message)) {
      if (message.has_summary()) {
        EXPECT_LE(message.summary().summary().server_step(), n - 3) << "sent before its step";
      }
    }
    for (int k = n; k < n + 3; ++k) {
      ASSERT_TRUE(next.Accept(steps_[k]).ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while ((summaries->empty() || summaries->back() < n) &&
           next.PopOutbound(generation, deadline, &message)) {
      if (message.has_summary()) {
        summaries->push_back(message.summary().summary().server_step());
        sent.push_back(message.SerializeAsString());
      }
    }
    *stats = next.stats();
    next.Stop();
  };
  std::vector<int> summaries;
  SessionStats stats;
  received(true, &summaries, &stats);
  std::vector<int> expected = held;
  expected.push_back(n);
  EXPECT_EQ(summaries, expected) << "the old server's summaries, then the first of the next";
  std::vector<std::string> old_summaries;
  for (const v1::ServerToDevice& m : undelivered.messages()) {
    if (m.has_summary()) old_summaries.push_back(m.SerializeAsString());
  }
  ASSERT_GE(sent.size(), old_summaries.size());
  EXPECT_EQ(std::vector<std::string>(sent.begin(), sent.begin() + old_summaries.size()),
            old_summaries) << "not the old server's own";
  EXPECT_EQ(stats.delivered_for_previous_server, undelivered.messages_size());
  EXPECT_EQ(stats.superseded_by_delivered, 1) << "the replay's summary of step " << n - 1;
  EXPECT_EQ(stats.restore_cycle_steps, n);
  // Without them the replay ends at step n - 2 (the first whose summary can still land on
  // its step) and summarizes it.
  summaries.clear();
  sent.clear();
  received(false, &summaries, &stats);
  ASSERT_FALSE(summaries.empty());
  EXPECT_EQ(summaries.front(), n - 2);
  EXPECT_EQ(summaries.back(), n);
  EXPECT_EQ(stats.superseded_by_delivered, 0);
  EXPECT_EQ(stats.restore_cycle_steps, n - 1);
  EXPECT_NE(sent.front(), old_summaries.front());
}

// A spatial session discards the previous server's summaries at the resume when they are
// not known to fit the device (Session::Attach): a hand-over that does not say what
// they were built after, or a device whose last summary is not that one. Its replay is
// then not shortened by them, and it sends nothing before the step after the resume's.
TEST_F(DurabilityTest, ASpatialSessionDiscardsHandedOverSummariesNotKnownToFit) {
  const ServerOptions server_options = SpatialServerOptions();
  const v1::LogHeader header = SpatialHeader();
  v1::HandOver undelivered;
  v1::ServerToDevice* summary = undelivered.add_messages();
  summary->mutable_summary()->mutable_summary()->set_server_step(14);
  v1::ServerToDevice* ahead = undelivered.add_messages();  // not of the restored history
  ahead->mutable_summary()->mutable_summary()->set_server_step(15);
  undelivered.add_messages()->mutable_ack()->set_received_through(14);  // not a hand-over's
  v1::HandOver built_after = undelivered;
  built_after.mutable_messages()->DeleteSubrange(1, 1);  // the summary of step 14 alone
  built_after.set_previous_summary_step(12);
  // Sent summaries that do not end with the one they were built after (12): no resend.
  v1::HandOver sent_not_chained = built_after;
  for (const int step : {10, 11}) {
    sent_not_chained.add_sent_summaries()->mutable_summary()->mutable_summary()->set_server_step(
        step);
  }
  // {hand-over, the device's last summary}: not said; said, the device's another; a
  // hole in the chain (the summary of step 15, which the session lacks, is not taken).
  const std::vector<std::pair<v1::HandOver, std::optional<int>>> cases = {
      {undelivered, 12}, {built_after, 11}, {built_after, std::nullopt},
      {sent_not_chained, 10},
      {[&] {
         v1::HandOver holed = undelivered;
         holed.set_previous_summary_step(12);
         return holed;
       }(),
       12}};
  for (const auto& [handed, device_summary] : cases) {
    Session session(header, VariableType::kPose2, server_options, SessionOptions());
    int restored = 0;
    ASSERT_TRUE(session.Restore({steps_.begin(), steps_.begin() + 15}, &restored).ok());
    session.Deliver(handed);
    EXPECT_EQ(session.stats().delivered_for_previous_server, 1);
    const int generation = session.Attach(15, device_summary);
    EXPECT_GE(session.stats().resume_discarded_summaries, 1);
    EXPECT_EQ(session.stats().resumes_continued, 0);
    for (int k = 15; k < 18; ++k) ASSERT_TRUE(session.Accept(steps_[k]).ok());
    std::vector<int> summaries;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    v1::ServerToDevice message;
    while ((summaries.empty() || summaries.back() < 17) &&
           session.PopOutbound(generation, deadline, &message)) {
      if (message.has_summary()) summaries.push_back(message.summary().summary().server_step());
    }
    ASSERT_FALSE(summaries.empty());
    for (const int step : summaries) EXPECT_GE(step, 16) << "a summary before the resume's step";
    EXPECT_EQ(session.stats().superseded_by_delivered, 0);
    EXPECT_EQ(session.stats().summaries_resent, 0);
    session.Stop();
  }
}

// A reconnect to the same spatial session whose device names as its last summary the
// last one the session sent lost nothing on the way: the summaries still queued for it
// fit and are sent (Session::Attach). One naming a summary sent before it (the cut
// stream lost the ones after it: the device does not acknowledge summaries) gets those
// again, first, the same bytes, and then what was queued. One naming a summary older
// than those kept (SessionOptions::resent_summaries; 0: only the last) has them
// discarded until the step after its Hello's.
TEST_F(DurabilityTest, AReconnectKeepsWhatWasQueuedAndResendsWhatTheStreamLost) {
  const ServerOptions server_options = SpatialServerOptions();
  const v1::LogHeader header = SpatialHeader();
  // {summaries kept before the last, how many before the last sent the device's last
  // is (0: the last itself), whether what was queued is kept}.
  struct Case {
    int kept;
    int back;
    bool fits;
  };
  for (const Case c : {Case{4, 0, true}, Case{4, 1, true}, Case{4, 4, true}, Case{4, 5, false},
                       Case{0, 1, false}, Case{1, 1, true}, Case{1, 2, false}}) {
    SCOPED_TRACE("kept " + std::to_string(c.kept) + ", the device's last " +
                 std::to_string(c.back) + " before the last sent");
    SessionOptions options;
    options.resent_summaries = c.kept;
    Session session(header, VariableType::kPose2, server_options, options);
    const int generation = session.Attach(0);
    std::vector<v1::ServerToDevice> sent;  // every summary sent, as written
    v1::ServerToDevice message;
    for (int k = 0; k < 10; ++k) {
      ASSERT_TRUE(session.Accept(steps_[k]).ok());
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
      while ((sent.empty() || sent.back().summary().summary().server_step() < k) &&
             session.PopOutbound(generation, deadline, &message)) {
        if (message.has_summary()) sent.push_back(message);
      }
    }
    ASSERT_EQ(sent.back().summary().summary().server_step(), 9);
    ASSERT_GT(static_cast<int>(sent.size()), c.back);
    // Two more steps whose summaries stay queued (the stream is gone), then the reconnect.
    for (int k = 10; k < 12; ++k) ASSERT_TRUE(session.Accept(steps_[k]).ok());
    const auto queued = [&] {
      std::vector<int> steps;
      const v1::HandOver undelivered = session.Undelivered();
      for (const v1::ServerToDevice& m : undelivered.messages()) {
        if (m.has_summary()) steps.push_back(m.summary().summary().server_step());
      }
      return steps;
    };
    const auto built = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while ((queued().empty() || queued().back() != 11) &&
           std::chrono::steady_clock::now() < built) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const std::vector<int> waiting = queued();
    ASSERT_FALSE(waiting.empty());
    EXPECT_EQ(waiting.back(), 11);
    const int last = static_cast<int>(sent.size()) - 1 - c.back;  // the device's last
    const int again =
        session.Attach(12, static_cast<int>(sent[last].summary().summary().server_step()));
    std::vector<std::string> resent;
    std::vector<int> summaries;
    while (session.PopOutbound(again, std::chrono::steady_clock::now() +
                                          std::chrono::milliseconds(300), &message)) {
      if (!message.has_summary()) continue;
      const int step = static_cast<int>(message.summary().summary().server_step());
      if (step <= 9) resent.push_back(message.SerializeAsString());
      if (step > 9) summaries.push_back(step);
    }
    const SessionStats stats = session.stats();
    if (c.fits) {
      std::vector<std::string> lost;
      for (int i = last + 1; i < static_cast<int>(sent.size()); ++i) {
        lost.push_back(sent[i].SerializeAsString());
      }
      EXPECT_EQ(resent, lost) << "the summaries sent after the device's last, again";
      EXPECT_EQ(summaries, waiting);
      EXPECT_EQ(stats.summaries_resent, c.back);
      EXPECT_EQ(stats.resume_discarded_summaries, 0);
      EXPECT_EQ(stats.resumes_continued, 1);
    } else {
      EXPECT_TRUE(resent.empty());
      EXPECT_TRUE(summaries.empty());
      EXPECT_EQ(stats.summaries_resent, 0);
      EXPECT_GE(stats.resume_discarded_summaries, 1);
      EXPECT_EQ(stats.resumes_continued, 0);
    }
    session.Stop();
  }
}

// A drained spatial session's hand-over (Session::Undelivered) says which summary its
// unsent ones were built after: the last it sent, and carries the last few it sent. A
// device whose Hello names that one as its last gets them from the next server on their
// steps, and the next server's own summaries from the step of the Hello on
// (Server::DeviceResumed with the newest handed-over summary known), not from the step
// after it. A device whose last is the one sent before (the cut stream lost the last)
// gets the lost one first, then the same. Without the sent ones (the control: a
// hand-over of a server that kept none) it gets neither: they are discarded and the
// next server waits for the step after the Hello's.
TEST_F(DurabilityTest, ASpatialSessionKeepsAHandedOverChainThatFitsTheDevice) {
  const ServerOptions server_options = SpatialServerOptions();
  const v1::LogHeader header = SpatialHeader();
  SessionOptions options;
  options.summary_hold_steps = 3;
  const int n = 18;  // steps_ has 24: the next server takes n .. n + 4
  v1::HandOver undelivered;
  int last_sent = -1;
  std::vector<std::string> sent;  // every summary the old server sent, as written
  {
    Session old(header, VariableType::kPose2, server_options, options);
    const int generation = old.Attach(0);
    for (int k = 0; k < n; ++k) {
      ASSERT_TRUE(old.Accept(steps_[k]).ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    const auto done = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    v1::ServerToDevice message;
    while (old.Undelivered().messages_size() == 0 ||
           old.Undelivered().messages(old.Undelivered().messages_size() - 1)
                   .summary().summary().server_step() != n - 1) {
      ASSERT_LT(std::chrono::steady_clock::now(), done) << "no summary of step " << n - 1;
      if (old.PopOutbound(generation, std::chrono::steady_clock::now() +
                                          std::chrono::milliseconds(50), &message) &&
          message.has_summary()) {
        last_sent = message.summary().summary().server_step();
        sent.push_back(message.SerializeAsString());
      }
    }
    while (old.PopOutbound(generation, std::chrono::steady_clock::now() +
                                           std::chrono::milliseconds(300), &message)) {
      if (message.has_summary()) {
        last_sent = message.summary().summary().server_step();
        sent.push_back(message.SerializeAsString());
      }
    }
    old.Halt();
    undelivered = old.Undelivered();
    old.Stop();
  }
  ASSERT_GE(last_sent, 0);
  ASSERT_TRUE(undelivered.has_previous_summary_step());
  EXPECT_EQ(undelivered.previous_summary_step(), last_sent);
  EXPECT_GT(undelivered.previous_summary_separators_size(), 0);
  ASSERT_GE(sent.size(), 2u);
  // The last sent (SessionOptions::resent_summaries before the last, and the last).
  const size_t kept = std::min<size_t>(sent.size(), SessionOptions().resent_summaries + 1);
  std::vector<std::string> handed_sent;
  for (const v1::ServerToDevice& m : undelivered.sent_summaries()) {
    handed_sent.push_back(m.SerializeAsString());
  }
  EXPECT_EQ(handed_sent, std::vector<std::string>(sent.end() - kept, sent.end()));
  v1::ServerToDevice before_last;
  ASSERT_TRUE(before_last.ParseFromString(sent[sent.size() - 2]));
  const int sent_before_last = static_cast<int>(before_last.summary().summary().server_step());
  std::vector<int> held;
  for (const v1::ServerToDevice& m : undelivered.messages()) {
    if (m.has_summary()) held.push_back(m.summary().summary().server_step());
  }
  ASSERT_FALSE(held.empty());
  EXPECT_GT(held.front(), last_sent);
  EXPECT_EQ(held.back(), n - 1);

  // The next server: the n logged steps, the hand-over, the device's resume at step n
  // saying `device_summary` was its last; its steps n .. n + 4.
  const auto next_server = [&](const v1::HandOver& handed, std::optional<int> device_summary,
                               std::vector<int>* summaries, SessionStats* stats) {
    Session next(header, VariableType::kPose2, server_options, options);
    int restored = 0;
    ASSERT_TRUE(next.Restore({steps_.begin(), steps_.begin() + n}, &restored).ok());
    next.Deliver(handed);
    const int generation = next.Attach(n, device_summary);
    v1::ServerToDevice message;
    for (int k = n; k < n + 5; ++k) {
      ASSERT_TRUE(next.Accept(steps_[k]).ok());
      std::this_thread::sleep_for(std::chrono::milliseconds(150));
    }
    while (next.PopOutbound(generation, std::chrono::steady_clock::now() +
                                            std::chrono::milliseconds(1500), &message)) {
      if (message.has_summary()) summaries->push_back(message.summary().summary().server_step());
    }
    *stats = next.stats();
    next.Stop();
  };
  std::vector<int> summaries;
  SessionStats stats;
  next_server(undelivered, last_sent, &summaries, &stats);
  EXPECT_EQ(stats.resumes_continued, 1);
  EXPECT_EQ(stats.resume_discarded_summaries, 0);
  EXPECT_EQ(stats.summaries_resent, 0);
  std::vector<int> expected = held;
  // Each due at the device's step k + 3, released once its step k + 2 is in.
  for (int k = n; k < n + 3; ++k) expected.push_back(k);
  EXPECT_EQ(summaries, expected) << "the old server's summaries, then the next's from step n";

  // The device's last summary is the one sent before the last (the last was lost).
  summaries.clear();
  next_server(undelivered, sent_before_last, &summaries, &stats);
  EXPECT_EQ(stats.resumes_continued, 1);
  EXPECT_EQ(stats.resume_discarded_summaries, 0);
  EXPECT_EQ(stats.summaries_resent, 1);
  expected.insert(expected.begin(), last_sent);
  EXPECT_EQ(summaries, expected) << "the lost one, the old server's unsent, the next's";

  // The control: the same device, a hand-over without the sent summaries.
  v1::HandOver without = undelivered;
  without.clear_sent_summaries();
  summaries.clear();
  next_server(without, sent_before_last, &summaries, &stats);
  EXPECT_EQ(stats.resumes_continued, 0);
  EXPECT_GE(stats.resume_discarded_summaries, 1);
  EXPECT_EQ(summaries, (std::vector<int>{n + 1, n + 2})) << "from the step after the resume's";
}

// A logged step the session would refuse (an edge to a variable that does not exist)
// ends the log there, like a corrupt record: the steps before it are restored and the
// rest is cut.
TEST_F(DurabilityTest, LoggedStepTheSessionWouldRefuseEndsTheLog) {
  {
    std::unique_ptr<StepLog> log;
    ASSERT_TRUE(StepLog::Create(LogFile(), header_, FsyncPolicy::kNever, &log).ok());
    for (int k = 0; k < 8; ++k) {
      StepMessage step = steps_[k];
      if (k == 5) step.edges.front().to = 999999;
      ASSERT_TRUE(log->Append(step).ok());
    }
  }
  OffloadServiceOptions options;
  options.wal_dir = dir_.string();
  OffloadService service(options);
  RecoverySummary summary;
  ASSERT_TRUE(service.Recover("", &summary).ok());
  EXPECT_EQ(summary.sessions, 1);
  EXPECT_EQ(summary.steps, 5);
  EXPECT_EQ(summary.cut_tails, 1);
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 5u);
  EXPECT_EQ(contents.tail_problem, "");
  service.Shutdown();
}

// At shutdown every session's map is exported; a new server imports it.
TEST_F(DurabilityTest, ShutdownExportsMapsThatAServerCanImport) {
  WriteLog(static_cast<int>(steps_.size()));
  const std::string exported = (dir_ / "export").string();
  {
    OffloadServiceOptions options;
    options.wal_dir = dir_.string();
    options.export_dir = exported;
    OffloadService service(options);
    RecoverySummary summary;
    ASSERT_TRUE(service.Recover("", &summary).ok());
    ASSERT_EQ(summary.steps, static_cast<int>(steps_.size()));
    service.Shutdown();
  }
  PoseGraph map;
  ASSERT_TRUE(ReadG2o(exported + "/dev-1.g2o", G2oReadOptions(), &map).ok());
  std::set<Key> poses;
  for (const StepMessage& step : steps_) poses.insert(step.new_poses.begin(), step.new_poses.end());
  EXPECT_EQ(map.vertices.size(), poses.size());

  OffloadServiceOptions options;
  options.wal_dir = (dir_ / "fresh").string();
  OffloadService service(options);
  RecoverySummary summary;
  ASSERT_TRUE(service.Recover(exported, &summary).ok());
  EXPECT_EQ(summary.imported_maps, 1);
  EXPECT_EQ(summary.steps, static_cast<int>(steps_.size()));
  service.Shutdown();
  // Imported sessions are logged like any other.
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog((dir_ / "fresh" / "dev-1.wal").string(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), steps_.size());
}

// A durable write that cannot finish (here the rename: a directory holds the name)
// leaves no PATH.tmp behind and the old file as it was.
TEST_F(DurabilityTest, FailedDurableWriteRemovesItsTemporaryFile) {
  const std::string path = (dir_ / "taken").string();
  std::filesystem::create_directories(dir_ / "taken" / "inside");
  const Status status = WriteFileDurably(path, "some text");
  ASSERT_FALSE(status.ok());
  EXPECT_THAT(status.message(), HasSubstr("cannot rename " + path + ".tmp"));
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp"));
  EXPECT_TRUE(std::filesystem::is_directory(path));
  ASSERT_TRUE(WriteFileDurably((dir_ / "free").string(), "some text").ok());
  EXPECT_EQ(std::filesystem::file_size(dir_ / "free"), 9u);
  EXPECT_FALSE(std::filesystem::exists(dir_ / "free.tmp"));
}

// A device's goodbye closes its session: its log goes only once the map is durably
// exported; a failed export keeps it (restored on the next start), and says so.
class GoodbyeTest : public DurabilityTest {
 protected:
  // Restores dev-1 from a log of 10 steps, then the device says goodbye; with
  // `again`, a new process of dev-1 then says Hello.
  void RestoreAndSayGoodbye(const std::string& export_dir, bool again = false) {
    WriteLog(10);
    OffloadServiceOptions options;
    options.wal_dir = dir_.string();
    options.fsync = FsyncPolicy::kNever;
    options.export_dir = export_dir;
    OffloadService service(options);
    RecoverySummary summary;
    ASSERT_TRUE(service.Recover("", &summary).ok());
    ASSERT_EQ(summary.steps, 10);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    ASSERT_NE(server, nullptr);
    auto stub = v1::Offload::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                                         grpc::InsecureChannelCredentials()));
    {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
      auto stream = stub->Connect(&context);
      const v1::DeviceToServer hello = DeviceHello(true, 10, 10);
      ASSERT_TRUE(stream->Write(hello));
      v1::ServerToDevice reply;
      ASSERT_TRUE(stream->Read(&reply));
      ASSERT_TRUE(reply.has_welcome());
      v1::DeviceToServer bye;
      bye.mutable_bye();
      ASSERT_TRUE(stream->Write(bye));
      stream->WritesDone();
      while (stream->Read(&reply)) {
      }
      EXPECT_TRUE(stream->Finish().ok());  // the session was closed before the call ended
    }
    if (again) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
      auto stream = stub->Connect(&context);
      const v1::DeviceToServer hello = DeviceHello();
      ASSERT_TRUE(stream->Write(hello));
      v1::ServerToDevice reply;
      ASSERT_TRUE(stream->Read(&reply));
      EXPECT_TRUE(reply.has_welcome());
      context.TryCancel();
      stream->Finish();
    }
    service.Shutdown();
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server->Wait();
  }
};

TEST_F(GoodbyeTest, AFailedExportKeepsTheLogAndLeavesNoTemporaryFile) {
  const std::filesystem::path exported = dir_ / "export";
  // The map's name is taken by a directory: the export's rename fails.
  std::filesystem::create_directories(exported / "dev-1.g2o" / "inside");
  RestoreAndSayGoodbye(exported.string());
  EXPECT_TRUE(std::filesystem::exists(LogFile()));
  EXPECT_FALSE(std::filesystem::exists(exported / "dev-1.g2o.tmp"));
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 10u);
}

// The kept log of a closed session is not overwritten by the device's next session: it
// is set aside as LOG.closed, whole.
TEST_F(GoodbyeTest, ANewSessionSetsTheKeptLogAside) {
  const std::filesystem::path exported = dir_ / "export";
  std::filesystem::create_directories(exported / "dev-1.g2o" / "inside");
  RestoreAndSayGoodbye(exported.string(), /*again=*/true);
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile() + ".closed", CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 10u);
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 0u);  // the new session's own log
}

TEST_F(GoodbyeTest, ADurableExportRemovesTheLog) {
  const std::filesystem::path exported = dir_ / "export";
  RestoreAndSayGoodbye(exported.string());
  EXPECT_FALSE(std::filesystem::exists(LogFile()));
  PoseGraph map;
  ASSERT_TRUE(ReadG2o((exported / "dev-1.g2o").string(), G2oReadOptions(), &map).ok());
  EXPECT_TRUE(std::filesystem::exists(exported / "dev-1.map"));
  EXPECT_FALSE(std::filesystem::exists(exported / "dev-1.g2o.tmp"));
}

// An idle session is closed like a goodbye: with a failed export its log is kept (and
// restored by the next start); with a durable export the log goes.
TEST_F(DurabilityTest, AnIdleSessionIsClosedAndItsLogKeptUntilTheExportIsDurable) {
  const std::filesystem::path exported = dir_ / "export";
  std::filesystem::create_directories(exported / "dev-1.g2o" / "inside");  // export fails
  WriteLog(10);
  OffloadServiceOptions options;
  options.wal_dir = dir_.string();
  options.fsync = FsyncPolicy::kNever;
  options.export_dir = exported.string();
  options.session_idle_s = 60.0;
  {
    OffloadService service(options);
    RecoverySummary summary;
    ASSERT_TRUE(service.Recover("", &summary).ok());
    service.Sweep(std::chrono::steady_clock::now());  // not idle long enough
    EXPECT_EQ(service.Stats().size(), 1u);
    service.Sweep(std::chrono::steady_clock::now() + std::chrono::seconds(61));
    EXPECT_EQ(service.Stats().size(), 0u);
    EXPECT_TRUE(std::filesystem::exists(LogFile()));
    EXPECT_FALSE(std::filesystem::exists(exported / "dev-1.g2o.tmp"));
  }
  std::filesystem::remove_all(exported / "dev-1.g2o");
  {
    OffloadService service(options);  // the kept log is restored, and now exported
    RecoverySummary summary;
    ASSERT_TRUE(service.Recover("", &summary).ok());
    EXPECT_EQ(summary.steps, 10);
    service.Sweep(std::chrono::steady_clock::now() + std::chrono::seconds(61));
    EXPECT_EQ(service.Stats().size(), 0u);
    EXPECT_FALSE(std::filesystem::exists(LogFile()));
    PoseGraph map;
    EXPECT_TRUE(ReadG2o((exported / "dev-1.g2o").string(), G2oReadOptions(), &map).ok());
  }
}

// Without an export directory an idle session's log is its only copy: kept.
TEST_F(DurabilityTest, AnIdleSessionWithoutExportDirectoryKeepsItsLog) {
  WriteLog(10);
  OffloadServiceOptions options;
  options.wal_dir = dir_.string();
  options.fsync = FsyncPolicy::kNever;
  options.session_idle_s = 60.0;
  OffloadService service(options);
  RecoverySummary summary;
  ASSERT_TRUE(service.Recover("", &summary).ok());
  service.Sweep(std::chrono::steady_clock::now() + std::chrono::seconds(61));
  EXPECT_EQ(service.Stats().size(), 0u);
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 10u);
}

std::string FileBytes(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream out;
  out << in.rdbuf();
  return out.str();
}

// A log the server cannot read is out of reach, not damaged: recovery refuses, naming
// the file and the errno, and leaves it where and as it is (it was set aside as
// .unreadable and never restored).
TEST_F(DurabilityTest, ALogThatCannotBeReadStopsRecoveryAndIsLeftAlone) {
  std::filesystem::create_directories(LogFile());  // open() works, read() fails: EISDIR
  OffloadServiceOptions options;
  options.wal_dir = dir_.string();
  OffloadService service(options);
  RecoverySummary summary;
  const Status status = service.Recover("", &summary);
  ASSERT_FALSE(status.ok());
  EXPECT_THAT(status.message(), HasSubstr("cannot read " + LogFile() + ": Is a directory"));
  EXPECT_THAT(status.message(), HasSubstr("not starting"));
  EXPECT_TRUE(std::filesystem::is_directory(LogFile()));
  EXPECT_FALSE(std::filesystem::exists(LogFile() + ".unreadable"));
}

TEST_F(DurabilityTest, ALogWithoutReadPermissionStopsRecoveryAndIsLeftAlone) {
  if (::geteuid() == 0) GTEST_SKIP() << "root reads any file";
  WriteLog(5);
  std::filesystem::permissions(LogFile(), std::filesystem::perms::none);
  OffloadServiceOptions options;
  options.wal_dir = dir_.string();
  OffloadService service(options);
  RecoverySummary summary;
  const Status status = service.Recover("", &summary);
  std::filesystem::permissions(LogFile(), std::filesystem::perms::owner_read |
                                              std::filesystem::perms::owner_write);
  ASSERT_FALSE(status.ok());
  EXPECT_THAT(status.message(), HasSubstr("cannot open " + LogFile() + ": Permission denied"));
  StepLogContents contents;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
  EXPECT_EQ(contents.steps.size(), 5u);
}

// A damaged record in the middle cuts the log there, as before, but the whole original
// is first kept beside it (LOG.damaged, then LOG.damaged.1, ...).
TEST_F(DurabilityTest, ADamagedRecordInTheMiddleIsCutAfterACopyOfTheWholeLog) {
  WriteLog(10);
  StepLogContents good;
  ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &good).ok());
  {
    std::fstream f(LogFile(), std::ios::binary | std::ios::in | std::ios::out);
    f.seekp(good.record_ends[5] - 3);  // inside step 4's record
    f.put('\x5a');
  }
  const std::string original = FileBytes(LogFile());
  for (const std::string copy : {".damaged", ".damaged.1"}) {
    {
      std::ofstream(LogFile(), std::ios::binary | std::ios::trunc) << original;
      OffloadServiceOptions options;
      options.wal_dir = dir_.string();
      options.fsync = FsyncPolicy::kNever;
      OffloadService service(options);
      RecoverySummary summary;
      ASSERT_TRUE(service.Recover("", &summary).ok());
      EXPECT_EQ(summary.cut_tails, 1);
      EXPECT_EQ(summary.steps, 4);
      service.Shutdown();
    }
    EXPECT_EQ(FileBytes(LogFile() + copy), original) << copy;
    StepLogContents contents;
    ASSERT_TRUE(ReadStepLog(LogFile(), CodecLimits(), &contents).ok());
    EXPECT_EQ(contents.steps.size(), 4u);
  }
}

}  // namespace
}  // namespace csslam
