// The server's service in process on a loopback port, driven by a raw gRPC client:
// hostile or wrong first messages are refused with a reason naming what is wrong, a
// session resumes across streams and tells where to resend from.
#include <atomic>
#include <chrono>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "net/offload_service.h"
#include "net/test/test_messages.h"

namespace csslam {
namespace {

using ::testing::HasSubstr;
using Stream = grpc::ClientReaderWriter<v1::DeviceToServer, v1::ServerToDevice>;

class NetServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    service_ = std::make_unique<OffloadService>(OffloadServiceOptions());
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port_);
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_NE(server_, nullptr);
    ASSERT_GT(port_, 0);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(port_),
                                   grpc::InsecureChannelCredentials());
    stub_ = v1::Offload::NewStub(channel_);
  }
  void TearDown() override {
    service_->Shutdown();
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server_->Wait();
  }

  static v1::DeviceToServer Hello(const std::string& id) { return TestHello(id); }

  // Sends `first`, returns the first answer's refusal reason ("" if none).
  std::string RefusalFor(const v1::DeviceToServer& first, v1::ServerToDevice* answer = nullptr) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    std::unique_ptr<Stream> stream = stub_->Connect(&context);
    EXPECT_TRUE(stream->Write(first));
    v1::ServerToDevice reply;
    if (!stream->Read(&reply)) return "<no answer>";
    if (answer != nullptr) *answer = reply;
    stream->WritesDone();
    context.TryCancel();
    stream->Finish();
    return reply.has_refusal() ? reply.refusal().reason() : "";
  }

  // Resumes device `id` (its next step `next_step`) on a new stream: the step the
  // session says to resend from, after checking that it was welcomed as a resume.
  int ResumedAt(const std::string& id, int next_step) {
    v1::DeviceToServer hello = Hello(id);
    hello.mutable_hello()->set_resume(true);
    hello.mutable_hello()->set_next_step(next_step);
    v1::ServerToDevice answer;
    EXPECT_EQ(RefusalFor(hello, &answer), "");
    EXPECT_TRUE(answer.has_welcome());
    EXPECT_TRUE(answer.welcome().resumed());
    return answer.has_welcome() ? answer.welcome().next_expected_step() : -1;
  }

  std::unique_ptr<OffloadService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Offload::Stub> stub_;
  int port_ = 0;
};

TEST_F(NetServiceTest, RefusesWrongFirstMessages) {
  v1::DeviceToServer ping;
  ping.mutable_ping();
  EXPECT_THAT(RefusalFor(ping), HasSubstr("first message of a stream must be a Hello"));

  v1::DeviceToServer m = Hello("d1");
  m.mutable_hello()->set_protocol_version(7);
  EXPECT_THAT(RefusalFor(m), HasSubstr("protocol version 7 is not supported"));

  m = Hello("bad id!");
  EXPECT_THAT(RefusalFor(m), HasSubstr("device_id: only letters"));

  m = Hello("d1");
  m.mutable_hello()->mutable_config()->set_config("temporal+zz");
  EXPECT_THAT(RefusalFor(m), HasSubstr("config.config"));

  m = Hello("d1");
  m.mutable_hello()->mutable_config()->set_config("fixed-lag");
  EXPECT_THAT(RefusalFor(m), HasSubstr("runs without a server"));

  m = Hello("d1");
  m.mutable_hello()->mutable_config()->set_variable_type(9);
  EXPECT_THAT(RefusalFor(m), HasSubstr("config.variable_type: variable type 9"));

  m = Hello("d1");
  m.mutable_hello()->mutable_config()->set_separator_size(0);
  EXPECT_THAT(RefusalFor(m), HasSubstr("config.separator_size: 0"));

  m = Hello("d1");
  m.mutable_hello()->set_next_step(-4);
  EXPECT_THAT(RefusalFor(m), HasSubstr("next_step -4"));

  // The last summary received is of a step the device has produced.
  for (const int last : {-1, 5, 6}) {
    m = Hello("d1");
    m.mutable_hello()->set_resume(true);
    m.mutable_hello()->set_next_step(5);
    m.mutable_hello()->set_oldest_step_held(5);
    m.mutable_hello()->set_last_summary_step(last);
    EXPECT_THAT(RefusalFor(m), HasSubstr("last_summary_step " + std::to_string(last) +
                                         " must satisfy 0 <= last_summary_step < next_step 5"));
  }
}

// A Hello is small: a big one (here a 1 MB token) is refused by its size, before its
// fields are looked at (issue 23 item 10).
TEST_F(NetServiceTest, RefusesAnOversizedHello) {
  v1::DeviceToServer hello = Hello("d1");
  hello.mutable_hello()->set_token(std::string(1 << 20, 't'));
  EXPECT_THAT(RefusalFor(hello), HasSubstr("a Hello of 104"));
  EXPECT_THAT(RefusalFor(hello), HasSubstr("bytes, at most 16384"));
  EXPECT_EQ(RefusalFor(Hello("d1")), "");  // the same Hello with no token is welcomed
}

TEST_F(NetServiceTest, RefusesMalformedAndOutOfOrderSteps) {
  for (const bool gap : {false, true}) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    std::unique_ptr<Stream> stream = stub_->Connect(&context);
    ASSERT_TRUE(stream->Write(Hello(gap ? "gap" : "nan")));
    v1::ServerToDevice reply;
    ASSERT_TRUE(stream->Read(&reply));
    ASSERT_TRUE(reply.has_welcome());
    EXPECT_EQ(reply.welcome().next_expected_step(), 0);
    v1::DeviceToServer step;
    step.mutable_step()->set_step(gap ? 3 : 0);
    step.mutable_step()->add_new_poses(0);
    step.mutable_step()->mutable_file_values()->add_sizes(3);
    for (double v : {0.0, gap ? 0.0 : std::nan(""), 0.0}) {
      step.mutable_step()->mutable_file_values()->add_data(v);
    }
    ASSERT_TRUE(stream->Write(step));
    std::string reason;
    while (stream->Read(&reply)) {
      if (reply.has_refusal()) reason = reply.refusal().reason();
    }
    const grpc::Status status = stream->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    if (gap) {
      EXPECT_THAT(reason, HasSubstr("sent step 3 but the session expects step 0"));
    } else {
      EXPECT_THAT(reason, HasSubstr("step 0.file_values.data[1]: not a finite number"));
    }
  }
}

// A decoded step the Server could not take (StepValidator) is refused with what and
// where; the steps accepted before it stay in the session.
TEST_F(NetServiceTest, RefusesAStepTheServerCannotTakeAndKeepsWhatItHas) {
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(20));
    std::unique_ptr<Stream> stream = stub_->Connect(&context);
    ASSERT_TRUE(stream->Write(Hello("v1")));
    v1::ServerToDevice reply;
    ASSERT_TRUE(stream->Read(&reply));
    ASSERT_TRUE(reply.has_welcome());
    ASSERT_TRUE(stream->Write(OnePoseStep(0)));
    ASSERT_TRUE(stream->Write(OnePoseStep(1, 1, 7)));  // pose 7: no step has brought it
    std::string reason;
    while (stream->Read(&reply)) {
      if (reply.has_refusal()) reason = reply.refusal().reason();
    }
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_THAT(reason, HasSubstr("v1: device v1: step 1"));
    EXPECT_THAT(reason, HasSubstr("7"));
  }
  EXPECT_EQ(ResumedAt("v1", 2), 1);  // step 0 kept, step 1 not taken
}

TEST_F(NetServiceTest, SessionResumesAndSaysWhereToResendFrom) {
  {
    grpc::ClientContext context;
    std::unique_ptr<Stream> stream = stub_->Connect(&context);
    ASSERT_TRUE(stream->Write(Hello("r1")));
    v1::ServerToDevice reply;
    ASSERT_TRUE(stream->Read(&reply));
    ASSERT_TRUE(reply.has_welcome());
    EXPECT_FALSE(reply.welcome().resumed());
    // Two steps of one pose each, the second tied to the first by odometry.
    ASSERT_TRUE(stream->Write(OnePoseStep(0)));
    ASSERT_TRUE(stream->Write(OnePoseStep(1, 0, 1)));
    // Wait for the acknowledgement of both.
    bool acked = false;
    while (!acked && stream->Read(&reply)) {
      acked = reply.has_ack() && reply.ack().received_through() == 1;
      EXPECT_FALSE(reply.has_refusal()) << reply.refusal().reason();
    }
    ASSERT_TRUE(acked);
    EXPECT_FALSE(reply.ack().durable());
    context.TryCancel();  // the link drops, no goodbye
    stream->Finish();
  }
  EXPECT_EQ(ResumedAt("r1", 2), 2);
  v1::DeviceToServer hello = Hello("r1");
  hello.mutable_hello()->set_resume(true);
  hello.mutable_hello()->set_next_step(2);
  v1::ServerToDevice answer;

  // Another configuration under the same id is refused while the session lives...
  hello.mutable_hello()->mutable_config()->set_config("spatial");
  EXPECT_THAT(RefusalFor(hello), HasSubstr("has a session with configuration temporal"));
  // ...and a new device process (resume = false) starts afresh.
  hello = Hello("r1");
  EXPECT_EQ(RefusalFor(hello, &answer), "");
  EXPECT_FALSE(answer.welcome().resumed());
  EXPECT_EQ(answer.welcome().next_expected_step(), 0);
}

// --summary_hold_steps (a fixed server time in steps): the summary of server step s
// goes only once the device has sent step s + N - 1; without it, when ready (here,
// before the next step: a one-pose cycle takes milliseconds, a step 300).
TEST(SummaryHoldTest, SummariesWaitForTheDevicesSteps) {
  for (const int hold : {0, 3}) {
    OffloadServiceOptions options;
    options.session.summary_hold_steps = hold;
    OffloadService service(options);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    ASSERT_NE(server, nullptr);
    std::unique_ptr<v1::Offload::Stub> stub = v1::Offload::NewStub(grpc::CreateChannel(
        "127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    std::unique_ptr<Stream> stream = stub->Connect(&context);
    ASSERT_TRUE(stream->Write(TestHello("hold-" + std::to_string(hold))));
    v1::ServerToDevice welcome;
    ASSERT_TRUE(stream->Read(&welcome));
    ASSERT_TRUE(welcome.has_welcome());
    std::atomic<int> sent{0};  // steps whose Write has begun
    std::mutex mutex;
    std::vector<std::pair<int, int>> arrivals;  // (server step, steps sent by then)
    std::thread reader([&] {
      v1::ServerToDevice message;
      while (stream->Read(&message)) {
        if (!message.has_summary()) continue;
        std::lock_guard<std::mutex> lock(mutex);
        arrivals.emplace_back(message.summary().summary().server_step(), sent.load());
      }
    });
    constexpr int kSteps = 8;
    for (int k = 0; k < kSteps; ++k) {
      sent = k + 1;
      ASSERT_TRUE(stream->Write(k == 0 ? OnePoseStep(0) : OnePoseStep(k, k - 1, k)));
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
    }
    context.TryCancel();
    reader.join();
    stream->Finish();
    std::lock_guard<std::mutex> lock(mutex);
    EXPECT_GE(arrivals.size(), 3u) << "hold " << hold;
    int on_time = 0;
    for (const auto& [server_step, sent_by_then] : arrivals) {
      if (hold > 0) {
        EXPECT_GE(sent_by_then, server_step + hold) << "summary of step " << server_step;
        EXPECT_LE(server_step, kSteps - hold) << "held until a step that never came";
      }
      on_time += sent_by_then == server_step + 1;
    }
    if (hold == 0) {
      EXPECT_GE(2 * on_time, static_cast<int>(arrivals.size()));
    }
    service.Shutdown();
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(2));
    server->Wait();
  }
}

}  // namespace
}  // namespace csslam
