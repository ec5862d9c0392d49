// Shared maps on the network (issue 27 items 1 and 5; docs/shared_maps.md "On the
// network"): the service in process on a loopback port, driven by a raw gRPC client.
// Maps share nothing; a device cannot name, read or write another map; hostile and
// garbled Hellos and steps are refused with a reason naming what is wrong; a member
// that leaves keeps its trajectory in the map; the members' logs restore the same
// joint map.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "net/admission.h"
#include "net/map_table.h"
#include "net/offload_service.h"
#include "net/test/test_messages.h"
#include "offload/map_server.h"

namespace csslam {
namespace {

using ::testing::HasSubstr;
using Stream = grpc::ClientReaderWriter<v1::DeviceToServer, v1::ServerToDevice>;
namespace fs = std::filesystem;

constexpr Key kDeviceSpan = Key{1} << MapServer::kDeviceKeyBits;

// Map alpha: a0 and a1, tied by an edge from a0's pose 3 to a1's pose 3. Map beta: b0.
constexpr char kMaps[] = "# test maps\nalpha a0,a1 alpha.inter_device.txt\nbeta b0\n";
constexpr char kAlphaEdges[] = "EDGE_SE2 0:3 1:3 0.1 1 0.05 1 0 0 1 0 1\n";

fs::path TempDir(const std::string& name) {
  const fs::path dir = fs::temp_directory_path() /
                       ("csslam_map_service_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

v1::DeviceToServer MapHello(const std::string& id, const std::string& map,
                            const std::string& token = "") {
  v1::DeviceToServer hello = TestHello(id, token);
  hello.mutable_hello()->set_map(map);
  return hello;
}

// Step k of a device's chain: its pose k, the odometry edge k-1 -> k (measurement
// slightly off the file values, so that the solve has work), and a loop closure
// 0 -> k every fifth step.
v1::DeviceToServer ChainStep(int k) {
  v1::DeviceToServer m = OnePoseStep(k, k - 1, k > 0 ? k : -1);
  v1::Step* step = m.mutable_step();
  if (k > 0) {
    step->mutable_edges(0)->set_measurement(1, 0.02);
    step->mutable_edges(0)->set_measurement(2, 0.01);
  }
  if (k >= 5 && k % 5 == 0) {
    v1::Edge* e = step->add_edges();
    e->set_id(1);
    e->set_from(0);
    e->set_to(k);
    for (double v : {1.0 * k, 0.0, 0.0}) e->add_measurement(v);
    e->set_information_dim(3);
    for (double v : {1.0, 0.0, 0.0, 1.0, 0.0, 1.0}) e->add_information_upper(v);
  }
  return m;
}

// One device's stream.
struct Client {
  grpc::ClientContext context;
  std::unique_ptr<Stream> stream;
  v1::ServerToDevice first;  // the Welcome or the Refusal
  std::vector<v1::ServerToDevice> received;
  int acked_through = -1;
  int last_summary_step = -1;
};

class MapServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = TempDir(::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::ofstream(dir_ / "maps") << kMaps;
    std::ofstream(dir_ / "alpha.inter_device.txt") << kAlphaEdges;
    auto maps = std::make_shared<MapTable>();
    ASSERT_TRUE(MapTable::Read((dir_ / "maps").string(), maps.get()).ok());
    options_.maps = maps;
    options_.export_dir = (dir_ / "export").string();
  }
  void TearDown() override {
    Stop();
    fs::remove_all(dir_);
  }

  void Start() {
    service_ = std::make_unique<OffloadService>(options_);
    RecoverySummary summary;
    ASSERT_TRUE(service_->Recover("", &summary).ok());
    recovered_ = summary;
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    stub_ = v1::Offload::NewStub(grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                                     grpc::InsecureChannelCredentials()));
  }
  void Stop() {
    if (service_ == nullptr) return;
    service_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server_->Wait();
    server_.reset();
    service_.reset();
  }

  // Opens a stream with `hello`: "" when welcomed, else the refusal's reason.
  std::string Open(const v1::DeviceToServer& hello, Client* c) {
    c->context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
    c->stream = stub_->Connect(&c->context);
    EXPECT_TRUE(c->stream->Write(hello));
    if (!c->stream->Read(&c->first)) return "<no answer>";
    if (c->first.has_refusal()) return c->first.refusal().reason();
    EXPECT_TRUE(c->first.has_welcome());
    return "";
  }
  // Reads until step `through` is acknowledged and (when `summary`) a summary of it
  // has come, or the stream ends; false then.
  static bool ReadUntil(Client* c, int through, bool summary) {
    v1::ServerToDevice m;
    while (c->acked_through < through || (summary && c->last_summary_step < through)) {
      if (!c->stream->Read(&m)) return false;
      if (m.has_ack()) c->acked_through = m.ack().received_through();
      if (m.has_summary()) c->last_summary_step = m.summary().summary().server_step();
      if (m.has_refusal()) {
        c->received.push_back(m);
        return false;
      }
      c->received.push_back(m);
    }
    return true;
  }
  // Sends steps [from, to) and waits for their Ack (and a summary of the last).
  static void SendChain(Client* c, int from, int to, bool summary = true) {
    for (int k = from; k < to; ++k) ASSERT_TRUE(c->stream->Write(ChainStep(k)));
    ASSERT_TRUE(ReadUntil(c, to - 1, summary)) << "step " << to - 1 << " not acknowledged";
  }
  static void Goodbye(Client* c) {
    v1::DeviceToServer bye;
    bye.mutable_bye();
    c->stream->Write(bye);
    c->stream->WritesDone();
    v1::ServerToDevice m;
    while (c->stream->Read(&m)) {
    }
    c->stream->Finish();
  }
  static void Drop(Client* c) {
    c->context.TryCancel();
    c->stream->Finish();
  }
  // The refusal a stream got after sending `message` (its first Read that refuses).
  static std::string RefusalAfter(Client* c, const v1::DeviceToServer& message) {
    c->stream->Write(message);
    v1::ServerToDevice m;
    while (c->stream->Read(&m)) {
      if (m.has_refusal()) return m.refusal().reason();
    }
    return "<no refusal>";
  }
  PoseGraph JointMap(const std::string& export_dir, const std::string& map) {
    PoseGraph graph;
    const Status read =
        ReadG2o((fs::path(export_dir) / "maps" / map / "joint.g2o").string(), G2oReadOptions(),
                &graph);
    EXPECT_TRUE(read.ok()) << read.message();
    return graph;
  }

  fs::path dir_;
  OffloadServiceOptions options_;
  RecoverySummary recovered_;
  std::unique_ptr<OffloadService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::Offload::Stub> stub_;
  int port_ = 0;
};

// Every key a summary names (separators, marginal, sparse priors, reloads).
std::set<Key> SummaryKeys(const v1::Summary& s) {
  std::set<Key> keys(s.separators().begin(), s.separators().end());
  keys.insert(s.marginal().keys().begin(), s.marginal().keys().end());
  for (const v1::Marginal& p : s.sparse_priors()) keys.insert(p.keys().begin(), p.keys().end());
  keys.insert(s.reloaded().begin(), s.reloaded().end());
  for (const v1::Edge& e : s.reloaded_edges()) {
    keys.insert(e.from());
    keys.insert(e.to());
  }
  return keys;
}

TEST(MapTableTest, ReadsMapsAndNamesTheLineOfAnError) {
  const fs::path dir = TempDir("table");
  std::ofstream(dir / "e.txt") << kAlphaEdges;
  MapTable table;
  ASSERT_TRUE(MapTable::Parse("alpha a0,a1 e.txt\n\n# c\nbeta b0\n", "maps", dir.string(), &table)
                  .ok());
  ASSERT_NE(table.Find("alpha"), nullptr);
  EXPECT_EQ(table.Find("alpha")->devices, (std::vector<std::string>{"a0", "a1"}));
  EXPECT_EQ(table.Find("alpha")->edges.size(), 1u);
  EXPECT_EQ(table.Find("alpha")->type, VariableType::kPose2);
  EXPECT_EQ(table.MapOf("a1"), table.Find("alpha"));
  EXPECT_EQ(table.Find("alpha")->IndexOf("a1"), 1);
  EXPECT_EQ(table.MapOf("b0"), table.Find("beta"));
  EXPECT_EQ(table.MapOf("c0"), nullptr);
  EXPECT_FALSE(table.Find("beta")->type.has_value());

  const auto error = [&](const std::string& text) {
    const Status status = MapTable::Parse(text, "maps", dir.string(), &table);
    EXPECT_FALSE(status.ok()) << text;
    return status.message();
  };
  EXPECT_THAT(error("alpha a0\nbeta a0\n"),
              HasSubstr("maps:2: device a0 is already a member of map alpha"));
  EXPECT_THAT(error("alpha a0\nalpha a1\n"), HasSubstr("maps:2: map alpha is listed twice"));
  EXPECT_THAT(error("al/pha a0\n"), HasSubstr("maps:1: map: only letters"));
  EXPECT_THAT(error("..x a0\n"), HasSubstr("must not start with '.'"));
  EXPECT_THAT(error("alpha a0,bad!\n"), HasSubstr("maps:1: 'bad!': device_id"));
  EXPECT_THAT(error("alpha\n"), HasSubstr("maps:1: expected NAME DEVICE_ID"));
  EXPECT_THAT(error("alpha a0 missing.txt\n"), HasSubstr("maps:1: map alpha: cannot read"));
  // The edges name device 1, which a one-device map does not have.
  EXPECT_THAT(error("alpha a0 e.txt\n"), HasSubstr("e.txt:1:"));
  fs::remove_all(dir);
}

// Two maps and their members at once: every message down names only its own device's
// keys, each map's joint map holds its own members' poses only, and the inter-device
// edge ties alpha's two devices (in alpha only).
TEST_F(MapServiceTest, MapsShareNothing) {
  Start();
  Client a0, a1, b0;
  ASSERT_EQ(Open(MapHello("a0", "alpha"), &a0), "");
  ASSERT_EQ(Open(MapHello("a1", "alpha"), &a1), "");
  ASSERT_EQ(Open(MapHello("b0", "beta"), &b0), "");
  SendChain(&a0, 0, 10);
  SendChain(&a1, 0, 10);
  SendChain(&b0, 0, 12);
  for (Client* c : {&a0, &a1, &b0}) {
    int summaries = 0;
    for (const v1::ServerToDevice& m : c->received) {
      if (!m.has_summary()) continue;
      ++summaries;
      for (const Key key : SummaryKeys(m.summary().summary())) {
        EXPECT_GE(key, 0);
        EXPECT_LT(key, 12) << "a summary names a key outside its device's own";
      }
    }
    EXPECT_GT(summaries, 0);
  }
  Goodbye(&a0);
  Goodbye(&a1);
  Goodbye(&b0);
  Stop();
  const PoseGraph alpha = JointMap(options_.export_dir, "alpha");
  const PoseGraph beta = JointMap(options_.export_dir, "beta");
  ASSERT_EQ(alpha.vertices.size(), 20u);
  ASSERT_EQ(beta.vertices.size(), 12u);
  for (const auto& [key, vertex] : alpha.vertices) {
    EXPECT_TRUE(key < 10 || (key >= kDeviceSpan && key < kDeviceSpan + 10)) << key;
  }
  for (const auto& [key, vertex] : beta.vertices) EXPECT_LT(key, 12);
  int inter_device = 0;
  for (const Edge& e : alpha.edges) {
    if ((e.from < kDeviceSpan) != (e.to < kDeviceSpan)) ++inter_device;
  }
  EXPECT_EQ(inter_device, 1);
  for (const Edge& e : beta.edges) EXPECT_TRUE(e.from < 12 && e.to < 12);
  // Tied: a1's pose 3 sits where the edge from a0's pose 3 puts it (a1 moved into a0's
  // frame), not at its own file value (3, 0, 0).
  const Eigen::VectorXd& a1_3 = alpha.vertices.at(kDeviceSpan + 3).value;
  EXPECT_GT(a1_3(1), 0.5);
  // Each member's trajectory in its own frame, beside the joint map.
  EXPECT_TRUE(fs::exists(fs::path(options_.export_dir) / "maps" / "alpha" / "a0.g2o"));
  EXPECT_TRUE(fs::exists(fs::path(options_.export_dir) / "maps" / "alpha" / "a1.map"));
}

// Hostile and garbled Hellos and steps naming another map or another device's keys:
// each refused with a reason naming what is wrong, the map left as it was.
TEST_F(MapServiceTest, RefusesRequestsNamingAnotherMapOrItsKeys) {
  const std::string tokens = (dir_ / "tokens").string();
  std::ofstream(tokens) << "a0 aaaaaaaaaaaaaaaaaaaa0\na1 aaaaaaaaaaaaaaaaaaaa1\n"
                        << "b0 bbbbbbbbbbbbbbbbbbbb0\ns1 ssssssssssssssssssss1\n";
  auto table = std::make_shared<TokenTable>();
  ASSERT_TRUE(TokenTable::Read(tokens, table.get()).ok());
  options_.tokens = table;
  Start();
  const std::string a0_token = "aaaaaaaaaaaaaaaaaaaa0";
  const auto refusal = [&](const v1::DeviceToServer& hello) {
    Client c;
    const std::string reason = Open(hello, &c);
    Drop(&c);
    return reason;
  };
  // A member naming another map, a map that does not exist (the same answer), no map.
  EXPECT_THAT(refusal(MapHello("a0", "beta", a0_token)),
              HasSubstr("device a0 is not a member of map beta"));
  EXPECT_THAT(refusal(MapHello("a0", "gamma", a0_token)),
              HasSubstr("device a0 is not a member of map gamma"));
  EXPECT_THAT(refusal(MapHello("a0", "", a0_token)),
              HasSubstr("a member of map alpha: its Hello must name it"));
  // A device of no map naming one.
  EXPECT_THAT(refusal(MapHello("s1", "alpha", "ssssssssssssssssssss1")),
              HasSubstr("device s1 is not a member of map alpha"));
  // Garbled map names (a path out of the log folder, an empty-looking one).
  EXPECT_THAT(refusal(MapHello("a0", "alpha/../beta", a0_token)),
              HasSubstr("hello.map: only letters"));
  EXPECT_THAT(refusal(MapHello("a0", "../beta", a0_token)),
              HasSubstr("hello.map: must not start with '.'"));
  EXPECT_THAT(refusal(MapHello("a0", ".", a0_token)), HasSubstr("must not start with '.'"));
  EXPECT_THAT(refusal(MapHello("a0", std::string(200, 'm'), a0_token)),
              HasSubstr("hello.map: must have 1 to 128 characters"));
  // Another device's token, to join its map as it: refused as any wrong token.
  EXPECT_THAT(refusal(MapHello("b0", "beta", a0_token)),
              HasSubstr("device b0: unknown device or wrong token"));
  // Another configuration than the map runs (once a member has opened it).
  Client a0;
  ASSERT_EQ(Open(MapHello("a0", "alpha", a0_token), &a0), "");
  SendChain(&a0, 0, 4, /*summary=*/false);
  v1::DeviceToServer other = MapHello("a1", "alpha", "aaaaaaaaaaaaaaaaaaaa1");
  other.mutable_hello()->mutable_config()->set_config("spatial");
  EXPECT_THAT(refusal(other), HasSubstr("map alpha runs configuration temporal/"));
  // SE(3) poses on a map whose inter-device edges are SE(2).
  other = MapHello("a1", "alpha", "aaaaaaaaaaaaaaaaaaaa1");
  other.mutable_hello()->mutable_config()->set_variable_type(1);
  EXPECT_THAT(refusal(other), HasSubstr("inter-device edges are between SE(2) poses"));

  // Steps that reach beyond the device's own keys: an edge into another device's key
  // range (map keys), a held key of a pose the other member does not have, a held key
  // naming the device itself as "another".
  v1::DeviceToServer step = ChainStep(4);
  step.mutable_step()->mutable_edges(0)->set_from(kDeviceSpan + 1);
  EXPECT_THAT(RefusalAfter(&a0, step),
              HasSubstr("step 4.edges[0] (1099511627777 -> 4): a key outside [0, 2^40)"));
  Drop(&a0);
  Client again;
  v1::DeviceToServer resume = MapHello("a0", "alpha", a0_token);
  resume.mutable_hello()->set_resume(true);
  resume.mutable_hello()->set_next_step(4);
  ASSERT_EQ(Open(resume, &again), "");
  EXPECT_EQ(again.first.welcome().next_expected_step(), 4);  // the bad step was not taken
  step = ChainStep(4);
  step.mutable_step()->add_held(MapServer::ForeignKey(1, 2));  // a1 has no poses yet
  EXPECT_THAT(RefusalAfter(&again, step), HasSubstr("step 4.held[1]: variable"));
  Drop(&again);
  Client third;
  resume.mutable_hello()->set_next_step(4);
  ASSERT_EQ(Open(resume, &third), "");
  step = ChainStep(4);
  step.mutable_step()->add_held(MapServer::ForeignKey(0, 1));  // itself, as "another"
  EXPECT_THAT(RefusalAfter(&third, step), HasSubstr("step 4.held[1]: variable"));
  Drop(&third);
  // Beta was never touched: b0 opens it afresh, at step 0.
  Client b0;
  ASSERT_EQ(Open(MapHello("b0", "beta", "bbbbbbbbbbbbbbbbbbbb0"), &b0), "");
  EXPECT_EQ(b0.first.welcome().next_expected_step(), 0);
  Drop(&b0);
}

// A member that leaves keeps its trajectory in the map: after a goodbye, the other
// member's summaries still carry it (tied through it) and the joint map holds it; a
// new run of the device that left is refused. An idle member leaves too, and may
// resume where it was.
TEST_F(MapServiceTest, AMemberThatLeavesKeepsItsTrajectory) {
  options_.session_idle_s = 0.3;
  Start();
  Client a0;
  ASSERT_EQ(Open(MapHello("a0", "alpha"), &a0), "");
  SendChain(&a0, 0, 10);
  Goodbye(&a0);
  Client rerun;
  EXPECT_THAT(Open(MapHello("a0", "alpha"), &rerun), HasSubstr("left map alpha"));
  Drop(&rerun);
  // a1 joins after a0 left and ties to its trajectory.
  Client a1;
  ASSERT_EQ(Open(MapHello("a1", "alpha"), &a1), "");
  SendChain(&a1, 0, 10);
  // a1 vanishes without a goodbye: idle after 0.3 s, so every member has left and the
  // joint map is exported while the map lives on.
  Drop(&a1);
  const fs::path joint = fs::path(options_.export_dir) / "maps" / "alpha" / "joint.g2o";
  for (int i = 0; i < 100 && !fs::exists(joint); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(fs::exists(joint)) << "no export once every member had left";
  PoseGraph exported = JointMap(options_.export_dir, "alpha");
  EXPECT_EQ(exported.vertices.size(), 20u);
  // The idle member resumes where it was.
  Client back;
  v1::DeviceToServer resume = MapHello("a1", "alpha");
  resume.mutable_hello()->set_resume(true);
  resume.mutable_hello()->set_next_step(10);
  ASSERT_EQ(Open(resume, &back), "");
  EXPECT_TRUE(back.first.welcome().resumed());
  EXPECT_EQ(back.first.welcome().next_expected_step(), 10);
  SendChain(&back, 10, 12);
  // a1's summary now covers a0's history too: its marginal spans a1's boundary only,
  // yet the estimate of a1's pose 3 is tied to a0's (not its own file value).
  Goodbye(&back);
  Stop();
  exported = JointMap(options_.export_dir, "alpha");
  EXPECT_EQ(exported.vertices.size(), 22u);
  int a0_poses = 0;
  for (const auto& [key, vertex] : exported.vertices) a0_poses += key < kDeviceSpan ? 1 : 0;
  EXPECT_EQ(a0_poses, 10);
  EXPECT_GT(exported.vertices.at(kDeviceSpan + 3).value(1), 0.5);
}

// The write-ahead log holds the joint map: a server restarted on the members' logs
// restores the map (every member's steps, the inter-device edge tying them) and exports
// the same joint map; each member resumes where its log ends.
TEST_F(MapServiceTest, TheLogsRestoreTheSameJointMap) {
  options_.wal_dir = (dir_ / "wal").string();
  options_.export_dir = (dir_ / "export1").string();
  Start();
  Client a0, a1;
  ASSERT_EQ(Open(MapHello("a0", "alpha"), &a0), "");
  ASSERT_EQ(Open(MapHello("a1", "alpha"), &a1), "");
  SendChain(&a0, 0, 12);
  SendChain(&a1, 0, 9);
  Drop(&a0);
  Drop(&a1);
  Stop();
  EXPECT_TRUE(fs::exists(dir_ / "wal" / "maps" / "alpha" / "a0.wal"));
  EXPECT_TRUE(fs::exists(dir_ / "wal" / "maps" / "alpha" / "a1.wal"));
  const PoseGraph before = JointMap(options_.export_dir, "alpha");

  options_.export_dir = (dir_ / "export2").string();
  Start();
  EXPECT_EQ(recovered_.shared_maps, 1);
  EXPECT_EQ(recovered_.shared_map_steps, 21);
  Client back;
  v1::DeviceToServer resume = MapHello("a1", "alpha");
  resume.mutable_hello()->set_resume(true);
  resume.mutable_hello()->set_next_step(9);
  ASSERT_EQ(Open(resume, &back), "");
  EXPECT_TRUE(back.first.welcome().resumed());
  EXPECT_EQ(back.first.welcome().next_expected_step(), 9);
  Drop(&back);
  Stop();
  const PoseGraph after = JointMap(options_.export_dir, "alpha");
  ASSERT_EQ(after.vertices.size(), before.vertices.size());
  // The same factors (their order follows the order of integration).
  const auto factors = [](const PoseGraph& graph) {
    std::set<std::tuple<Key, Key, std::vector<double>>> out;
    for (const Edge& e : graph.edges) {
      out.emplace(e.from, e.to,
                  std::vector<double>(e.measurement.data(),
                                      e.measurement.data() + e.measurement.size()));
    }
    return out;
  };
  EXPECT_EQ(after.edges.size(), before.edges.size());
  EXPECT_EQ(factors(after), factors(before));
  EXPECT_EQ(before.edges.size(), 11u + 8u + 2u + 1u + 1u);  // odometry, closures, tie
  EXPECT_EQ(after.fixed, before.fixed);
  double largest = 0.0;
  for (const auto& [key, vertex] : before.vertices) {
    ASSERT_EQ(after.vertices.count(key), 1u) << key;
    largest = std::max(largest, (after.vertices.at(key).value - vertex.value).cwiseAbs().maxCoeff());
  }
  // Solved from another schedule of cycles (the restore's catch-up chunks): the same
  // optimum to the solver's tolerance.
  EXPECT_LT(largest, 1e-4);
  EXPECT_GT(after.vertices.at(kDeviceSpan + 3).value(1), 0.5);  // tied, as before
}

// A member's log with a torn end (a crash mid-write: here bytes appended) is cut after
// a durable copy, the steps before it kept, and the map restored with the other
// member's log whole; a folder of logs of a map --maps_file does not define is left
// alone (not restored, not removed).
TEST_F(MapServiceTest, ADamagedMemberLogIsCutAndAnUnknownMapLeftAlone) {
  options_.wal_dir = (dir_ / "wal").string();
  Start();
  Client a0, a1;
  ASSERT_EQ(Open(MapHello("a0", "alpha"), &a0), "");
  ASSERT_EQ(Open(MapHello("a1", "alpha"), &a1), "");
  SendChain(&a0, 0, 6, /*summary=*/false);
  SendChain(&a1, 0, 5, /*summary=*/false);
  Drop(&a0);
  Drop(&a1);
  Stop();
  const fs::path log = dir_ / "wal" / "maps" / "alpha" / "a1.wal";
  const auto whole = fs::file_size(log);
  std::ofstream(log, std::ios::app | std::ios::binary) << std::string("\x07\x00\x00", 3);
  fs::create_directories(dir_ / "wal" / "maps" / "gamma");
  fs::copy_file(dir_ / "wal" / "maps" / "alpha" / "a0.wal", dir_ / "wal" / "maps" / "gamma" / "a0.wal");
  Start();
  EXPECT_EQ(recovered_.shared_maps, 1);
  EXPECT_EQ(recovered_.shared_map_steps, 11);
  EXPECT_EQ(recovered_.cut_tails, 1);
  EXPECT_EQ(fs::file_size(log), whole);  // cut back to its last whole record
  EXPECT_TRUE(fs::exists(log.string() + ".damaged"));
  EXPECT_TRUE(fs::exists(dir_ / "wal" / "maps" / "gamma" / "a0.wal"));
  Client back;
  v1::DeviceToServer resume = MapHello("a1", "alpha");
  resume.mutable_hello()->set_resume(true);
  resume.mutable_hello()->set_next_step(5);
  ASSERT_EQ(Open(resume, &back), "");
  EXPECT_EQ(back.first.welcome().next_expected_step(), 5);
  Drop(&back);
}

}  // namespace
}  // namespace csslam
