// What DeviceLink's resume Hello says of the summaries it received (Hello.last_summary_step,
// which Session::Attach matches against the last summary sent on the record of what is
// queued): against a fake server that ends the first stream after sending summaries,
// the Hello of the second names the last one; a summary the link could not decode
// (the device never sees it) leaves the field unset from then on.
#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "net/device_link.h"
#include "net/proto/csslam.grpc.pb.h"

namespace csslam {
namespace {

// Records every Hello. The first stream: Welcome, then, once step 1 is in, a summary
// of step 0 and one of step 1 (kind 99, which no build decodes, if `undecodable`), and
// the stream ends. Later streams: Welcome, then kept open until the test ends.
class FakeOffload final : public v1::Offload::Service {
 public:
  explicit FakeOffload(bool undecodable) : undecodable_(undecodable) {}

  grpc::Status Connect(grpc::ServerContext* context,
                       grpc::ServerReaderWriter<v1::ServerToDevice, v1::DeviceToServer>* stream)
      override {
    v1::DeviceToServer in;
    if (!stream->Read(&in) || !in.has_hello()) return grpc::Status::CANCELLED;
    int stream_index = 0;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      hellos_.push_back(in.hello());
      stream_index = static_cast<int>(hellos_.size());
      changed_.notify_all();
    }
    v1::ServerToDevice welcome;
    welcome.mutable_welcome()->set_protocol_version(v1::PROTOCOL_VERSION_CURRENT);
    // The first stream has nothing yet: the device sends every step from 0.
    welcome.mutable_welcome()->set_next_expected_step(stream_index > 1 ? in.hello().next_step()
                                                                       : 0);
    if (!stream->Write(welcome)) return grpc::Status::CANCELLED;
    if (stream_index > 1) {
      while (!context->IsCancelled() && stream->Read(&in)) {
      }
      return grpc::Status::OK;
    }
    while (stream->Read(&in)) {
      if (in.has_step() && in.step().step() == 1) break;
    }
    for (int step = 0; step < 2; ++step) {
      v1::ServerToDevice summary;
      summary.mutable_summary()->mutable_summary()->set_kind(
          step == 1 && undecodable_ ? 99 : 1);
      summary.mutable_summary()->mutable_summary()->set_server_step(step);
      stream->Write(summary);
    }
    return grpc::Status::OK;  // the stream ends: the device resumes
  }

  // The Hellos received, once there are `n` of them (or after 20 s).
  std::vector<v1::Hello> WaitForHellos(size_t n) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_for(lock, std::chrono::seconds(20), [&] { return hellos_.size() >= n; });
    return hellos_;
  }

 private:
  const bool undecodable_;
  std::mutex mutex_;
  std::condition_variable changed_;
  std::vector<v1::Hello> hellos_;
};

StepMessage OnePose(int step) {
  StepMessage message;
  message.step = step;
  message.new_poses = {step};
  message.file_values = {Eigen::Vector3d::Zero()};
  message.held = {step};
  return message;
}

TEST(DeviceLinkHelloTest, AResumeNamesTheLastSummaryReceived) {
  for (const bool undecodable : {false, true}) {
    FakeOffload service(undecodable);
    grpc::ServerBuilder builder;
    int port = 0;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    ASSERT_NE(port, 0);
    DeviceLinkOptions options;
    options.servers = {"127.0.0.1:" + std::to_string(port)};
    options.device_id = "d1";
    options.config.config = "spatial";
    DeviceLink link(options);
    link.Start();
    link.Push(OnePose(0));
    link.Push(OnePose(1));
    const std::vector<v1::Hello> hellos = service.WaitForHellos(2);
    ASSERT_EQ(hellos.size(), 2u);
    EXPECT_FALSE(hellos[0].resume());
    EXPECT_FALSE(hellos[0].has_last_summary_step()) << "no summary received yet";
    EXPECT_TRUE(hellos[1].resume());
    EXPECT_EQ(hellos[1].next_step(), 2);
    EXPECT_EQ(link.stats().summaries_received, 2) << link.stats().last_error;
    if (undecodable) {
      EXPECT_FALSE(hellos[1].has_last_summary_step()) << "a summary the device never saw";
      EXPECT_EQ(link.stats().decode_errors, 1);
    } else {
      ASSERT_TRUE(hellos[1].has_last_summary_step());
      EXPECT_EQ(hellos[1].last_summary_step(), 1);
    }
    link.Finish(0.5);
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(1));
  }
}

}  // namespace
}  // namespace csslam
