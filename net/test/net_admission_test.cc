// Admission (net/admission.h): the tokens file reader refuses bad files naming
// file:line; the service, given a token table, admits a device only with its own
// token, and refuses a wrong, a missing, or another device's token with
// UNAUTHENTICATED and one reason that does not say which; a refused Hello leaves the
// session it named untouched; DeviceLink reports the refusal as one (not a link fault).
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include <unistd.h>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "net/admission.h"
#include "net/device_link.h"
#include "net/directory_lock.h"
#include "net/host_port.h"
#include "net/offload_service.h"
#include "net/test/test_messages.h"

namespace csslam {
namespace {

using ::testing::HasSubstr;
using Stream = grpc::ClientReaderWriter<v1::DeviceToServer, v1::ServerToDevice>;

constexpr char kTokenA[] = "a-token-of-device-a-0123456789";
constexpr char kTokenB[] = "b-token-of-device-b-9876543210";

std::string ParseError(const std::string& text) {
  TokenTable table;
  const Status status = TokenTable::Parse(text, "tokens", &table);
  return status.ok() ? "<ok>" : status.message();
}

TEST(TokenTableTest, ReadsCommentsBlankLinesAndTabsAndChecksEachPair) {
  TokenTable table;
  const std::string text = std::string("# devices of the lab\n\n  d1   ") + kTokenA +
                           "\n\td-2.x_y\t" + kTokenB + "\r\n   # indented comment\n";
  const Status status = TokenTable::Parse(text, "tokens", &table);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_EQ(table.size(), 2);
  EXPECT_TRUE(table.Check("d1", kTokenA));
  EXPECT_TRUE(table.Check("d-2.x_y", kTokenB));
  EXPECT_FALSE(table.Check("d1", kTokenB));       // another device's token
  EXPECT_FALSE(table.Check("d-2.x_y", kTokenA));
  EXPECT_FALSE(table.Check("d1", ""));            // no token
  EXPECT_FALSE(table.Check("d1", std::string(kTokenA).substr(1)));  // a prefix is not it
  EXPECT_FALSE(table.Check("d1", std::string(kTokenA) + "x"));
  EXPECT_FALSE(table.Check("d3", kTokenA));       // unknown device
  EXPECT_FALSE(table.Check("", ""));
}

TEST(TokenTableTest, RefusesBadFilesNamingFileAndLine) {
  const std::string a = std::string(" ") + kTokenA + "\n";
  EXPECT_EQ(ParseError(""), "tokens: no tokens (expected lines DEVICE_ID TOKEN)");
  EXPECT_EQ(ParseError("# only a comment\n\n"),
            "tokens: no tokens (expected lines DEVICE_ID TOKEN)");
  EXPECT_EQ(ParseError("d1" + a + "d2\n"), "tokens:2: expected DEVICE_ID TOKEN, found 1 field");
  EXPECT_EQ(ParseError("\nd1" + a + "d2 " + kTokenB + " extra\n"),
            "tokens:3: expected DEVICE_ID TOKEN, found 3 fields");
  EXPECT_EQ(ParseError("d1" + a + "#\nd1 " + kTokenB + "\n"),
            "tokens:3: device d1 is listed twice (first on line 1)");
  EXPECT_EQ(ParseError("d1 short-token\n"),
            "tokens:1: the token of device d1 has 11 characters, at least 16 are needed");
  EXPECT_EQ(ParseError("d/1" + a), "tokens:1: device_id: only letters, digits, '-', '_' and '.'");
  EXPECT_EQ(ParseError(std::string(129, 'd') + a),
            "tokens:1: device_id: must have 1 to 128 characters");
  EXPECT_EQ(ParseError("d1 " + std::string(kTokenA) + "\x01\n"),
            "tokens:1: the token of device d1 has a character that is not printable ASCII");
  // A refusal never shows the token.
  EXPECT_THAT(ParseError("d1 short-token\n"), ::testing::Not(HasSubstr("short-token")));
}

TEST(TokenTableTest, ReadNamesThePath) {
  const std::string path = ::testing::TempDir() + "/csslam_tokens_test.txt";
  TokenTable table;
  std::remove(path.c_str());
  Status status = TokenTable::Read(path, &table);
  EXPECT_EQ(status.message(), "cannot read the tokens file " + path);
  {
    std::ofstream out(path);
    out << "d1 " << kTokenA << "\nd2\n";
  }
  status = TokenTable::Read(path, &table);
  EXPECT_EQ(status.message(), path + ":2: expected DEVICE_ID TOKEN, found 1 field");
  {
    std::ofstream out(path);
    out << "d1 " << kTokenA << "\n";
  }
  status = TokenTable::Read(path, &table);
  ASSERT_TRUE(status.ok()) << status.message();
  EXPECT_TRUE(table.Check("d1", kTokenA));
  std::remove(path.c_str());
}

TEST(AdmissionTest, LoopbackAddresses) {
  for (const char* a : {"127.0.0.1:50051", "127.0.0.1:0", "127.8.9.10:1", "localhost:50051",
                        "LocalHost:1", "[::1]:50051", "[::ffff:127.0.0.1]:5"}) {
    EXPECT_TRUE(IsLoopbackAddress(a)) << a;
  }
  for (const char* a : {"0.0.0.0:50051", "[::]:50051", "10.0.0.1:50051", "128.0.0.1:1",
                        "example.com:50051", "localhost.example.com:1", "unix:/tmp/s",
                        "127.0.0.1", "[::1", "", "::1:50051", "[::ffff:10.0.0.1]:5"}) {
    EXPECT_FALSE(IsLoopbackAddress(a)) << a;
  }
}

// Addresses as --listen and --server take them (issue 24 item 1): HOST:PORT or
// [IPV6]:PORT, a port of digits in range; anything else names what is wrong.
TEST(AdmissionTest, HostPortParsing) {
  std::string host;
  int port = -1;
  ASSERT_TRUE(ParseHostPort("127.0.0.1:50051", 0, &host, &port).ok());
  EXPECT_EQ(host, "127.0.0.1");
  EXPECT_EQ(port, 50051);
  ASSERT_TRUE(ParseHostPort("[::1]:65535", 1, &host, &port).ok());
  EXPECT_EQ(host, "::1");
  EXPECT_EQ(port, 65535);
  ASSERT_TRUE(ParseHostPort("localhost:0", 0, &host, &port).ok());
  const struct {
    const char* address;
    int min_port;
    const char* phrase;
  } bad[] = {{"notanaddress", 0, "has no port"},
             {"127.0.0.1", 0, "has no port"},
             {":50051", 0, "has no host"},
             {"127.0.0.1:", 0, "port '' is not a number"},
             {"127.0.0.1:99999", 0, "port 99999 is outside [0, 65535]"},
             {"127.0.0.1:65536", 0, "port 65536 is outside"},
             {"127.0.0.1:0", 1, "port 0 is outside [1, 65535]"},
             {"127.0.0.1:notaport", 1, "port 'notaport' is not a number"},
             {"127.0.0.1:+80", 1, "is not a number"},
             {"::1:50051", 1, "an IPv6 host goes in brackets"},
             {"[::1]50051", 1, "is not [IPV6]:PORT"},
             {"unix:/tmp/socket", 1, "is not a number"}};
  for (const auto& b : bad) {
    const Status status = ParseHostPort(b.address, b.min_port, &host, &port);
    EXPECT_FALSE(status.ok()) << b.address;
    EXPECT_THAT(status.message(), ::testing::HasSubstr(b.phrase)) << b.address;
  }
  // A hostile address is quoted short.
  const Status status = ParseHostPort(std::string(100000, 'x'), 1, &host, &port);
  EXPECT_LT(status.message().size(), 200u);
}

// JoinHostPort is ParseHostPort's inverse: an IPv6 literal gets brackets (HAProxy hands
// csslam_health a server's address without them), a name or IPv4 address none.
TEST(AdmissionTest, HostPortJoining) {
  EXPECT_EQ(JoinHostPort("127.0.0.1", 50051), "127.0.0.1:50051");
  EXPECT_EQ(JoinHostPort("localhost", 1), "localhost:1");
  EXPECT_EQ(JoinHostPort("::1", 50051), "[::1]:50051");
  EXPECT_EQ(JoinHostPort("[::1]", 50051), "[::1]:50051");
  EXPECT_EQ(JoinHostPort("fe80::1%eth0", 7), "[fe80::1%eth0]:7");
  for (const char* host : {"127.0.0.1", "::1", "2001:db8::42", "server.example"}) {
    std::string parsed;
    int port = 0;
    ASSERT_TRUE(ParseHostPort(JoinHostPort(host, 65535), 1, &parsed, &port).ok()) << host;
    EXPECT_EQ(parsed, host);
    EXPECT_EQ(port, 65535);
  }
}

// One server per --wal_dir: a second lock on the folder is refused naming it and the
// holder's pid (flock conflicts between two opens, even in one process); released
// when its holder goes.
TEST(AdmissionTest, DirectoryLockIsExclusiveAndReleased) {
  const std::string dir = ::testing::TempDir() + "/directory_lock_test";
  std::unique_ptr<DirectoryLock> first;
  ASSERT_TRUE(DirectoryLock::Acquire(dir, &first).ok());
  std::unique_ptr<DirectoryLock> second;
  bool held = false;
  const Status refused = DirectoryLock::Acquire(dir, &second, &held);
  ASSERT_FALSE(refused.ok());
  EXPECT_TRUE(held);
  EXPECT_THAT(refused.message(),
              ::testing::HasSubstr(dir + " is in use by another csslam_server (pid " +
                                   std::to_string(::getpid()) + ")"));
  first.reset();
  EXPECT_TRUE(DirectoryLock::Acquire(dir, &second, &held).ok());
  EXPECT_FALSE(held);
  // A folder that cannot be made is an I/O failure, not another holder.
  std::unique_ptr<DirectoryLock> third;
  EXPECT_FALSE(DirectoryLock::Acquire("/dev/null/wal", &third, &held).ok());
  EXPECT_FALSE(held);
}

// The service with tokens for d1 and d2, on a loopback port.
class AdmissionServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto tokens = std::make_shared<TokenTable>();
    const Status status = TokenTable::Parse(
        std::string("d1 ") + kTokenA + "\nd2 " + kTokenB + "\n", "tokens", tokens.get());
    ASSERT_TRUE(status.ok()) << status.message();
    OffloadServiceOptions options;
    options.tokens = tokens;
    service_ = std::make_unique<OffloadService>(options);
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(port_, 0);
    stub_ = v1::Offload::NewStub(grpc::CreateChannel(address(), grpc::InsecureChannelCredentials()));
  }
  void TearDown() override {
    service_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server_->Wait();
  }
  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }

  static v1::DeviceToServer Hello(const std::string& id, const std::string& token) {
    return TestHello(id, token);
  }

  struct Answer {
    bool welcomed = false;
    std::string refusal;
    grpc::Status status;
  };
  // One stream: the Hello, the first answer, and (when refused) the call's status.
  Answer Connect(const v1::DeviceToServer& hello) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    std::unique_ptr<Stream> stream = stub_->Connect(&context);
    EXPECT_TRUE(stream->Write(hello));
    Answer answer;
    v1::ServerToDevice reply;
    if (stream->Read(&reply)) {
      answer.welcomed = reply.has_welcome();
      if (reply.has_refusal()) answer.refusal = reply.refusal().reason();
    }
    stream->WritesDone();
    if (answer.welcomed) context.TryCancel();
    answer.status = stream->Finish();
    return answer;
  }

  void ExpectRefused(const v1::DeviceToServer& hello, const std::string& id) {
    const Answer answer = Connect(hello);
    EXPECT_FALSE(answer.welcomed);
    EXPECT_EQ(answer.refusal, "device " + id + ": unknown device or wrong token");
    EXPECT_EQ(answer.status.error_code(), grpc::StatusCode::UNAUTHENTICATED);
    EXPECT_EQ(answer.status.error_message(), answer.refusal);
  }

  std::unique_ptr<OffloadService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::Offload::Stub> stub_;
  int port_ = 0;
};

TEST_F(AdmissionServiceTest, AdmitsOnlyADeviceWithItsOwnToken) {
  EXPECT_TRUE(Connect(Hello("d1", kTokenA)).welcomed);
  EXPECT_TRUE(Connect(Hello("d2", kTokenB)).welcomed);
  ExpectRefused(Hello("d1", "a-wrong-token-of-enough-length"), "d1");  // wrong token
  ExpectRefused(Hello("d1", ""), "d1");                                // missing token
  ExpectRefused(Hello("d1", kTokenB), "d1");  // d2's valid token, d1's session
  ExpectRefused(Hello("d9", kTokenA), "d9");  // unknown device: the same answer
}

TEST_F(AdmissionServiceTest, ARefusedHelloLeavesTheSessionItNamedAlone) {
  // d1 opens its session and sends a step; the stream stays open.
  grpc::ClientContext context;
  std::unique_ptr<Stream> stream = stub_->Connect(&context);
  ASSERT_TRUE(stream->Write(Hello("d1", kTokenA)));
  v1::ServerToDevice reply;
  ASSERT_TRUE(stream->Read(&reply));
  ASSERT_TRUE(reply.has_welcome());
  v1::DeviceToServer step;
  step.mutable_step()->set_step(0);
  step.mutable_step()->add_new_poses(0);
  step.mutable_step()->mutable_file_values()->add_sizes(3);
  for (double v : {0.0, 0.0, 0.0}) step.mutable_step()->mutable_file_values()->add_data(v);
  step.mutable_step()->add_held(0);
  ASSERT_TRUE(stream->Write(step));
  bool acked = false;
  while (!acked && stream->Read(&reply)) acked = reply.has_ack();
  ASSERT_TRUE(acked);

  // d2, with its own valid token, asks for d1's session: as a new process (which
  // would discard it) and as a resume (which would take it over). Both are refused.
  v1::DeviceToServer hello = Hello("d1", kTokenB);
  ExpectRefused(hello, "d1");
  hello.mutable_hello()->set_resume(true);
  hello.mutable_hello()->set_next_step(1);
  ExpectRefused(hello, "d1");

  // d1's session is the one it opened, still attached to its stream.
  const auto stats = service_->Stats();
  ASSERT_EQ(stats.size(), 1u);
  EXPECT_EQ(stats[0].first, "d1");
  EXPECT_EQ(stats[0].second.steps_received, 1);
  v1::DeviceToServer ping;
  ping.mutable_ping();
  EXPECT_TRUE(stream->Write(ping));
  ASSERT_TRUE(stream->Read(&reply));
  EXPECT_FALSE(reply.has_refusal());
  context.TryCancel();
  stream->Finish();
}

// DeviceLink's view: a wrong token is a refusal (the app exits with it), a right one
// connects.
TEST_F(AdmissionServiceTest, DeviceLinkReportsTheRefusal) {
  for (const bool right : {false, true}) {
    DeviceLinkOptions options;
    options.servers = {address()};
    options.device_id = "d1";
    options.token = right ? kTokenA : "not-the-token-of-d1-at-all";
    options.config.config = "temporal";
    options.connect_timeout_s = 5.0;
    DeviceLink link(options);
    link.Start();
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(20);
    while (!link.refused() && !link.connected() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    EXPECT_EQ(link.refused(), !right);
    EXPECT_EQ(link.connected(), right);
    if (!right) {
      EXPECT_EQ(link.stats().last_error,
                "server refused: device d1: unknown device or wrong token");
      EXPECT_EQ(link.stats().connections, 0);
    }
    link.Finish(1.0);
  }
}

}  // namespace
}  // namespace csslam
