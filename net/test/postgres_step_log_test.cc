// The PostgreSQL session logs (net/postgres_step_log.h) against a temporary cluster
// (run under net/test/with_postgres.sh, which sets CSSLAM_PG_URI): every step back,
// one owner per session, a bad row cut, a clear error for an unreachable database.
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <libpq-fe.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "net/offload_service.h"
#include "net/postgres_step_log.h"
#include "net/session_map.h"
#include "net/test/test_messages.h"
#include "offload/device.h"

namespace csslam {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using Clock = std::chrono::steady_clock;
using Stream = grpc::ClientReaderWriter<v1::DeviceToServer, v1::ServerToDevice>;

double SecondsSince(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// An OffloadService on a loopback port of its own: one server of a fleet.
class ServerOnPort {
 public:
  explicit ServerOnPort(const OffloadServiceOptions& options)
      : service_(std::make_unique<OffloadService>(options)) {
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    stub_ = v1::Offload::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port),
                                                     grpc::InsecureChannelCredentials()));
  }
  ~ServerOnPort() {
    service_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server_->Wait();
  }
  OffloadService& service() { return *service_; }
  v1::Offload::Stub& stub() { return *stub_; }

 private:
  std::unique_ptr<OffloadService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::Offload::Stub> stub_;
};

// One device's stream, driven by hand: Hello, steps of one pose each (test_messages.h).
class DeviceStream {
 public:
  // Sends the Hello (a resume from `next_step` when `resume`); the first answer.
  DeviceStream(v1::Offload::Stub& stub, const std::string& id, bool resume, int next_step) {
    context_.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    stream_ = stub.Connect(&context_);
    v1::DeviceToServer hello = TestHello(id);
    hello.mutable_hello()->set_resume(resume);
    hello.mutable_hello()->set_next_step(next_step);
    hello.mutable_hello()->set_oldest_step_held(next_step);
    stream_->Write(hello);
    welcomed_ = stream_->Read(&first_) && first_.has_welcome();
  }
  ~DeviceStream() {
    if (finished_) return;
    context_.TryCancel();
    while (stream_->Read(&first_)) {
    }
    stream_->Finish();
  }
  bool welcomed() const { return welcomed_; }
  const v1::Welcome& welcome() const { return first_.welcome(); }
  // Sends steps [from, to) and waits for their durable Ack; false if it never comes.
  bool Steps(int from, int to) {
    for (int k = from; k < to; ++k) {
      if (!stream_->Write(k == 0 ? OnePoseStep(0) : OnePoseStep(k, k - 1, k))) return false;
    }
    v1::ServerToDevice message;
    while (stream_->Read(&message)) {
      if (message.has_ack() && message.ack().durable() &&
          message.ack().received_through() == to - 1) {
        return true;
      }
    }
    return false;
  }
  // Bye, then the end of the call: its status.
  grpc::Status Bye() {
    v1::DeviceToServer bye;
    bye.mutable_bye();
    stream_->Write(bye);
    stream_->WritesDone();
    v1::ServerToDevice message;
    while (stream_->Read(&message)) {
    }
    return Finish();
  }
  // Ends the stream as a cut link does; the call's status.
  grpc::Status Cut() {
    context_.TryCancel();
    return Finish();
  }
  // The status of a call the server ended without a welcome.
  grpc::Status Finish() {
    if (!finished_) status_ = stream_->Finish();
    finished_ = true;
    return status_;
  }

 private:
  grpc::ClientContext context_;
  std::unique_ptr<Stream> stream_;
  v1::ServerToDevice first_;
  bool welcomed_ = false;
  bool finished_ = false;
  grpc::Status status_;
};

class PostgresStepLogTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const char* uri = std::getenv("CSSLAM_PG_URI");
    // Never a skip: the binaries come with scripts/setup.sh.
    ASSERT_NE(uri, nullptr) << "run under net/test/with_postgres.sh (CSSLAM_PG_URI unset)";
    options_.conninfo = uri;
    ASSERT_TRUE(PostgresLogStore::Connect(options_, &store_).ok());
    ManhattanOptions manhattan;
    manhattan.poses = 60;
    manhattan.grid_size = 5;
    manhattan.loop_closure_probability = 0.3;
    DeviceOptions device_options;
    device_options.window_size = 20;
    Device device(VariableType::kPose2, device_options);
    for (const Step& step : MakeSteps(GenerateManhattan(manhattan), 5)) {
      steps_.push_back(device.AddStep(step));
      device.Solve(step);
    }
    id_ = std::string("pg-") + ::testing::UnitTest::GetInstance()->current_test_info()->name();
    header_.set_device_id(id_);
    header_.mutable_config()->set_config("temporal");
    header_.mutable_config()->set_variable_type(0);
    header_.mutable_config()->set_separator_size(20);
    header_.mutable_config()->set_server_iterations(5);
    header_.mutable_config()->set_server_function_tolerance(1e-8);
  }

  // A step as its wire form, to compare two steps whole.
  static std::string Wire(const StepMessage& step) {
    v1::Step proto;
    ToProto(step, &proto);
    std::string bytes;
    proto.SerializeToString(&bytes);
    return bytes;
  }

  // Runs SQL on a connection of the test's own.
  void Sql(const std::string& sql) {
    PGconn* conn = PQconnectdb(options_.conninfo.c_str());
    ASSERT_EQ(PQstatus(conn), CONNECTION_OK) << PQerrorMessage(conn);
    PGresult* result = PQexec(conn, sql.c_str());
    EXPECT_TRUE(PQresultStatus(result) == PGRES_COMMAND_OK ||
                PQresultStatus(result) == PGRES_TUPLES_OK)
        << sql << ": " << PQresultErrorMessage(result);
    PQclear(result);
    PQfinish(conn);
  }

  PostgresLogOptions options_;
  std::unique_ptr<PostgresLogStore> store_;
  std::vector<StepMessage> steps_;
  v1::LogHeader header_;
  std::string id_;
};

TEST_F(PostgresStepLogTest, EveryStepReadsBackOnAnotherConnection) {
  ASSERT_GE(steps_.size(), 10u);
  {
    std::unique_ptr<StepLog> log;
    bool busy = true;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());
    EXPECT_FALSE(busy);
    EXPECT_THAT(log->path(), HasSubstr(id_));
    EXPECT_FALSE(log->is_file());
    for (const StepMessage& step : steps_) ASSERT_TRUE(log->Append(step).ok());
  }
  // Another store: another server of the fleet.
  std::unique_ptr<PostgresLogStore> other;
  ASSERT_TRUE(PostgresLogStore::Connect(options_, &other).ok());
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> log;
  bool busy = true;
  ASSERT_TRUE(other->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  EXPECT_FALSE(busy);
  ASSERT_TRUE(stored.found);
  EXPECT_EQ(stored.tail_problem, "");
  EXPECT_EQ(stored.header.device_id(), id_);
  EXPECT_EQ(stored.header.config().config(), "temporal");
  EXPECT_EQ(stored.header.config().separator_size(), 20);
  ASSERT_EQ(stored.steps.size(), steps_.size());
  for (size_t k = 0; k < steps_.size(); ++k) EXPECT_EQ(Wire(stored.steps[k]), Wire(steps_[k])) << k;
  // Appending continues after the last step; a step twice is refused by the key.
  EXPECT_FALSE(log->Append(steps_.back()).ok());
}

TEST_F(PostgresStepLogTest, OneOwnerAtATimeAndTakenOverWhenReleased) {
  std::unique_ptr<StepLog> held;
  bool busy = true;
  ASSERT_TRUE(store_->Create(header_, &held, &busy).ok());
  ASSERT_TRUE(held->Append(steps_[0]).ok());
  std::unique_ptr<PostgresLogStore> other;
  PostgresLogOptions short_wait = options_;
  short_wait.lock_wait_s = 0.3;
  ASSERT_TRUE(PostgresLogStore::Connect(short_wait, &other).ok());
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> log;
  const Clock::time_point start = Clock::now();
  const Status refused = other->Open(id_, CodecLimits(), &stored, &log, &busy);
  EXPECT_GE(SecondsSince(start), 0.25);  // it waited lock_wait_s for the owner
  EXPECT_FALSE(refused.ok());
  EXPECT_TRUE(busy);
  EXPECT_THAT(refused.message(), HasSubstr("held by another server"));
  EXPECT_EQ(log, nullptr);
  std::unique_ptr<StepLog> created;
  EXPECT_FALSE(other->Create(header_, &created, &busy).ok());
  EXPECT_TRUE(busy);
  held.reset();  // the owner goes (as its connection does when its process dies)
  ASSERT_TRUE(other->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  EXPECT_TRUE(stored.found);
  EXPECT_EQ(stored.steps.size(), 1u);
}

// A drain's hand-over: what the old server had not sent goes with the log to the next
// Open, once (a later Open, a new device process's Create do not find it again).
TEST_F(PostgresStepLogTest, WhatAServerHadNotSentGoesToTheNextOpenOnce) {
  v1::HandOver undelivered;
  undelivered.add_messages()->mutable_summary()->mutable_summary()->set_server_step(3);
  undelivered.add_messages()->mutable_loop_closure()->set_step(4);
  undelivered.set_previous_summary_step(2);  // what they were built after (Session::Attach)
  undelivered.add_previous_summary_separators(7);
  {
    std::unique_ptr<StepLog> log;
    bool busy = false;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());
    for (int k = 0; k < 5; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
    ASSERT_TRUE(store_->SaveUndelivered(id_, undelivered).ok());
  }
  std::unique_ptr<PostgresLogStore> other;
  ASSERT_TRUE(PostgresLogStore::Connect(options_, &other).ok());
  SessionLogStore::Stored stored;
  bool busy = false;
  {
    std::unique_ptr<StepLog> log;
    ASSERT_TRUE(other->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
    EXPECT_EQ(stored.steps.size(), 5u);
    EXPECT_EQ(stored.undelivered.SerializeAsString(), undelivered.SerializeAsString());
  }
  {
    std::unique_ptr<StepLog> log;
    ASSERT_TRUE(other->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
    EXPECT_EQ(stored.steps.size(), 5u);
    EXPECT_EQ(stored.undelivered.messages_size(), 0) << "taken by the Open before";
    EXPECT_FALSE(stored.undelivered.has_previous_summary_step());
    ASSERT_TRUE(other->SaveUndelivered(id_, undelivered).ok());
  }
  {
    std::unique_ptr<StepLog> log;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());  // a new device process
  }
  std::unique_ptr<StepLog> log;
  ASSERT_TRUE(other->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  EXPECT_EQ(stored.undelivered.messages_size(), 0) << "deleted with the log it came with";
}

TEST_F(PostgresStepLogTest, CreateReplacesAndRemoveDeletes) {
  {
    std::unique_ptr<StepLog> log;
    bool busy = false;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());
    for (int k = 0; k < 5; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
  }
  {
    std::unique_ptr<StepLog> log;
    bool busy = false;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());  // a new device process
    ASSERT_TRUE(log->Append(steps_[0]).ok());
  }
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> log;
  bool busy = false;
  ASSERT_TRUE(store_->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  EXPECT_EQ(stored.steps.size(), 1u);
  ASSERT_TRUE(store_->Remove(id_).ok());
  log.reset();
  ASSERT_TRUE(store_->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  EXPECT_FALSE(stored.found);
  EXPECT_EQ(log, nullptr);
}

TEST_F(PostgresStepLogTest, ABadRowEndsTheLogAndIsCut) {
  {
    std::unique_ptr<StepLog> log;
    bool busy = false;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());
    for (int k = 0; k < 6; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
  }
  Sql("UPDATE csslam_steps SET record = '\\x0a05ffffffffff'::bytea WHERE device_id = '" + id_ +
      "' AND step = 3");
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> log;
  bool busy = false;
  ASSERT_TRUE(store_->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  ASSERT_TRUE(stored.found);
  EXPECT_EQ(stored.steps.size(), 3u);
  EXPECT_THAT(stored.tail_problem, HasSubstr("device " + id_ + " at step 3"));
  // The bad step and those after it are gone: appending resumes at step 3.
  EXPECT_TRUE(log->Append(steps_[3]).ok());
}

TEST_F(PostgresStepLogTest, AnUnreachableDatabaseIsNamedWithoutItsPassword) {
  PostgresLogOptions bad;
  bad.conninfo = "postgresql://csslam:s3cret@127.0.0.1:1/postgres";
  bad.connect_timeout_s = 2;
  std::unique_ptr<PostgresLogStore> store;
  const Status status = PostgresLogStore::Connect(bad, &store);
  ASSERT_FALSE(status.ok());
  EXPECT_THAT(status.message(), HasSubstr("postgresql://csslam:***@127.0.0.1:1/postgres"));
  EXPECT_THAT(status.message(), HasSubstr("Connection refused"));  // libpq's own words
  EXPECT_THAT(status.message(), Not(HasSubstr("s3cret")));
  EXPECT_EQ(store, nullptr);
}

TEST_F(PostgresStepLogTest, AMapIsSavedAndReplaced) {
  ASSERT_TRUE(store_->SaveMap(id_, "VERTEX_SE2 0 0 0 0\n", "csslam_map 1\n").ok());
  ASSERT_TRUE(store_->SaveMap(id_, "VERTEX_SE2 0 1 2 3\n", "csslam_map 1\nsteps 1\n").ok());
  PGconn* conn = PQconnectdb(options_.conninfo.c_str());
  ASSERT_EQ(PQstatus(conn), CONNECTION_OK);
  const std::string sql = "SELECT g2o, map FROM csslam_maps WHERE device_id = '" + id_ + "'";
  PGresult* result = PQexec(conn, sql.c_str());
  ASSERT_EQ(PQresultStatus(result), PGRES_TUPLES_OK);
  ASSERT_EQ(PQntuples(result), 1);
  EXPECT_STREQ(PQgetvalue(result, 0, 0), "VERTEX_SE2 0 1 2 3\n");
  EXPECT_STREQ(PQgetvalue(result, 0, 1), "csslam_map 1\nsteps 1\n");
  PQclear(result);
  PQfinish(conn);
}

// --import_dir with the logs in the store: a saved map becomes a stored log, unless the
// store holds a log of that device already (newer than any map: kept as it is).
TEST_F(PostgresStepLogTest, ImportedMapsDoNotReplaceStoredLogs) {
  const std::filesystem::path dir =
      std::filesystem::path(::testing::TempDir()) / ("pg_import_" + id_);
  std::filesystem::remove_all(dir);
  PoseGraph estimate;
  for (const StepMessage& step : steps_) {
    for (size_t i = 0; i < step.new_poses.size(); ++i) {
      estimate.vertices[step.new_poses[i]] = Vertex{VariableType::kPose2, step.file_values[i]};
    }
  }
  estimate.fixed.insert(0);
  v1::LogHeader fresh = header_;
  fresh.set_device_id(id_ + "-fresh");
  ASSERT_TRUE(SaveSessionMap(dir.string(), header_, steps_, estimate).ok());
  ASSERT_TRUE(SaveSessionMap(dir.string(), fresh, steps_, estimate).ok());
  {
    std::unique_ptr<StepLog> log;
    bool busy = false;
    ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());
    for (int k = 0; k < 3; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
  }
  ASSERT_TRUE(store_->Remove(fresh.device_id()).ok());
  {
    OffloadServiceOptions options;
    options.log_store = std::shared_ptr<SessionLogStore>(std::move(store_));
    OffloadService service(options);
    RecoverySummary summary;
    ASSERT_TRUE(service.Recover(dir.string(), &summary).ok());
    EXPECT_EQ(summary.imported_maps, 1);  // the fresh device's only
    service.Shutdown();
  }
  ASSERT_TRUE(PostgresLogStore::Connect(options_, &store_).ok());
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> log;
  bool busy = false;
  ASSERT_TRUE(store_->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
  EXPECT_EQ(stored.steps.size(), 3u);  // not the map's
  log.reset();
  ASSERT_TRUE(store_->Open(fresh.device_id(), CodecLimits(), &stored, &log, &busy).ok());
  ASSERT_TRUE(stored.found);
  EXPECT_EQ(stored.steps.size(), steps_.size());  // logged again from the map
  std::filesystem::remove_all(dir);
}

// Open waits (lock_wait_s) for a session's owner to let go, and has it the moment it
// does: a drained server's devices are not sent away to retry.
TEST_F(PostgresStepLogTest, OpenWaitsForTheOwnerToLetGo) {
  std::unique_ptr<StepLog> held;
  bool busy = true;
  ASSERT_TRUE(store_->Create(header_, &held, &busy).ok());
  ASSERT_TRUE(held->Append(steps_[0]).ok());
  std::unique_ptr<PostgresLogStore> other;
  PostgresLogOptions waiting = options_;
  waiting.lock_wait_s = 10.0;
  ASSERT_TRUE(PostgresLogStore::Connect(waiting, &other).ok());
  std::thread release([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    held.reset();
  });
  const Clock::time_point start = Clock::now();
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> log;
  const Status opened = other->Open(id_, CodecLimits(), &stored, &log, &busy);
  const double waited = SecondsSince(start);
  release.join();
  ASSERT_TRUE(opened.ok()) << opened.message();
  EXPECT_FALSE(busy);
  EXPECT_EQ(stored.steps.size(), 1u);
  EXPECT_GE(waited, 0.25);
  EXPECT_LT(waited, 5.0);
  // The wait was the lock's only: appending does not inherit the lock timeout.
  EXPECT_TRUE(log->Append(steps_[1]).ok());
}

// A log whose connection is lost (here: its backend terminated, as when the database
// restarts or a standby is promoted) connects again, takes its session back and goes
// on; if the database then lacks steps the session had logged, it says so.
TEST_F(PostgresStepLogTest, AppendReconnectsAfterALostConnection) {
  std::unique_ptr<StepLog> log;
  bool busy = false;
  ASSERT_TRUE(store_->Create(header_, &log, &busy).ok());
  for (int k = 0; k < 3; ++k) ASSERT_TRUE(log->Append(steps_[k]).ok());
  const std::string kill_owner =
      "SELECT pg_terminate_backend(pid) FROM pg_locks WHERE locktype = 'advisory' AND "
      "pid <> pg_backend_pid()";
  Sql(kill_owner);
  ASSERT_TRUE(log->Append(steps_[3]).ok());
  ASSERT_TRUE(log->Append(steps_[4]).ok());
  SessionLogStore::Stored stored;
  std::unique_ptr<StepLog> other;
  PostgresLogOptions no_wait = options_;
  no_wait.lock_wait_s = 0.0;
  std::unique_ptr<PostgresLogStore> second;
  ASSERT_TRUE(PostgresLogStore::Connect(no_wait, &second).ok());
  EXPECT_FALSE(second->Open(id_, CodecLimits(), &stored, &other, &busy).ok());
  EXPECT_TRUE(busy);  // the reconnected log owns the session again
  // Steps lost behind its back (an asynchronous standby): refused, named.
  Sql("DELETE FROM csslam_steps WHERE device_id = '" + id_ + "' AND step = 4");
  Sql(kill_owner);
  const Status lost = log->Append(steps_[5]);
  ASSERT_FALSE(lost.ok());
  EXPECT_THAT(lost.message(), HasSubstr("acknowledged steps are missing"));
}

TEST_F(PostgresStepLogTest, BadOptionsAreRefused) {
  PostgresLogOptions bad = options_;
  bad.lock_wait_s = -1.0;
  std::unique_ptr<PostgresLogStore> store;
  const Status status = PostgresLogStore::Connect(bad, &store);
  EXPECT_FALSE(status.ok());
  EXPECT_THAT(status.message(), HasSubstr("lock_wait_s"));
  bad = options_;
  bad.reconnect_s = -1.0;
  EXPECT_THAT(PostgresLogStore::Connect(bad, &store).message(), HasSubstr("reconnect_s"));
  bad = options_;
  bad.conninfo = "";
  EXPECT_FALSE(PostgresLogStore::Connect(bad, &store).ok());
}

// A resuming device whose log is gone (it said goodbye on one server) is paged in on
// another from the map in csslam_maps, and the map that server saves at its next
// goodbye holds every step's pose and edge, the old ones and the new.
TEST_F(PostgresStepLogTest, AResumingDeviceIsRestoredFromItsMapInTheStore) {
  {
    OffloadServiceOptions options;
    options.log_store = std::shared_ptr<SessionLogStore>(std::move(store_));
    ServerOnPort a(options);
    DeviceStream device(a.stub(), id_, /*resume=*/false, 0);
    ASSERT_TRUE(device.welcomed());
    ASSERT_TRUE(device.Steps(0, 10));
    EXPECT_TRUE(device.Bye().ok());
  }
  ASSERT_TRUE(PostgresLogStore::Connect(options_, &store_).ok());
  bool found = false;
  std::string g2o, map;
  ASSERT_TRUE(store_->LoadMap(id_, &found, &g2o, &map).ok());
  ASSERT_TRUE(found);
  {
    SessionLogStore::Stored stored;
    std::unique_ptr<StepLog> log;
    bool busy = false;
    ASSERT_TRUE(store_->Open(id_, CodecLimits(), &stored, &log, &busy).ok());
    EXPECT_FALSE(stored.found);  // the goodbye removed the log
  }
  {
    OffloadServiceOptions options;  // no --export_dir: the table is all there is
    options.log_store = std::shared_ptr<SessionLogStore>(std::move(store_));
    ServerOnPort b(options);
    DeviceStream device(b.stub(), id_, /*resume=*/true, 10);
    ASSERT_TRUE(device.welcomed());
    EXPECT_TRUE(device.welcome().resumed());
    EXPECT_EQ(device.welcome().next_expected_step(), 10);
    ASSERT_TRUE(device.Steps(10, 15));
    EXPECT_TRUE(device.Bye().ok());
  }
  ASSERT_TRUE(PostgresLogStore::Connect(options_, &store_).ok());
  ASSERT_TRUE(store_->LoadMap(id_, &found, &g2o, &map).ok());
  SessionMap loaded;
  ASSERT_TRUE(ParseSessionMap(id_, g2o, "g2o", map, "map", CodecLimits(), &loaded).ok());
  ASSERT_EQ(loaded.steps.size(), 15u);
  int poses = 0, edges = 0;
  for (const StepMessage& step : loaded.steps) {
    poses += static_cast<int>(step.new_poses.size());
    edges += static_cast<int>(step.edges.size());
  }
  EXPECT_EQ(poses, 15);
  EXPECT_EQ(edges, 14);
}

// A drain: a new stream is told to retry (UNAVAILABLE, not refused), a session whose
// stream ends is handed over at once, and another server restores it without waiting
// for the drained one to stop.
TEST_F(PostgresStepLogTest, ADrainingServerHandsASessionOverWhenItsStreamEnds) {
  OffloadServiceOptions options;
  options.log_store = std::shared_ptr<SessionLogStore>(std::move(store_));
  ServerOnPort a(options);
  DeviceStream device(a.stub(), id_, /*resume=*/false, 0);
  ASSERT_TRUE(device.welcomed());
  ASSERT_TRUE(device.Steps(0, 12));
  a.service().Drain();
  {
    DeviceStream stranger(a.stub(), id_ + "-new", /*resume=*/false, 0);
    EXPECT_FALSE(stranger.welcomed());
    const grpc::Status status = stranger.Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE);
    EXPECT_THAT(status.error_message(), HasSubstr("draining"));
  }
  EXPECT_TRUE(device.Steps(12, 14));  // still served while its stream lasts
  device.Cut();
  std::unique_ptr<PostgresLogStore> other_store;
  PostgresLogOptions waiting = options_;
  waiting.lock_wait_s = 10.0;
  ASSERT_TRUE(PostgresLogStore::Connect(waiting, &other_store).ok());
  OffloadServiceOptions other_options;
  other_options.log_store = std::shared_ptr<SessionLogStore>(std::move(other_store));
  ServerOnPort b(other_options);
  const Clock::time_point start = Clock::now();
  DeviceStream resumed(b.stub(), id_, /*resume=*/true, 14);
  ASSERT_TRUE(resumed.welcomed());
  EXPECT_LT(SecondsSince(start), 5.0);  // handed over, not held until a stop
  EXPECT_TRUE(resumed.welcome().resumed());
  EXPECT_EQ(resumed.welcome().next_expected_step(), 14);
  EXPECT_TRUE(resumed.Steps(14, 16));
  EXPECT_TRUE(resumed.Bye().ok());
}

TEST(RedactConninfoTest, PasswordsAreHidden) {
  EXPECT_EQ(RedactConninfo("postgresql://u:pw@h:5432/db"), "postgresql://u:***@h:5432/db");
  EXPECT_EQ(RedactConninfo("postgres://u@h/db"), "postgres://u@h/db");
  EXPECT_EQ(RedactConninfo("host=h user=u password=pw dbname=d"),
            "host=h user=u password=*** dbname=d");
  EXPECT_EQ(RedactConninfo("postgresql:///db?host=/tmp&password=pw&user=u"),
            "postgresql:///db?host=/tmp&password=***&user=u");
}

}  // namespace
}  // namespace csslam
