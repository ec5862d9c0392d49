#include "net/device_link.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include <glog/logging.h>
#include <grpcpp/grpcpp.h>

#include "net/admission.h"
#include "net/host_port.h"
#include "net/proto/csslam.grpc.pb.h"

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;

// A dense summary on 300 SE(3) separators is ~1.3 MB; leave room for spatial reloads.
constexpr int kMaxMessageBytes = 64 << 20;

SteadyClock::duration Seconds(double s) {
  return std::chrono::duration_cast<SteadyClock::duration>(std::chrono::duration<double>(s));
}

}  // namespace

int AffinityIndex(const std::string& device_id, int n) {
  CHECK_GT(n, 0);
  // FNV-1a: std::hash is not specified to be stable across builds or runs.
  std::uint64_t h = 1469598103934665603ull;
  for (const unsigned char c : device_id) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return static_cast<int>(h % static_cast<std::uint64_t>(n));
}

bool DeviceLinkOptions::IsValid(std::string* error) const {
  if (servers.empty()) {
    *error = "no server address";
    return false;
  }
  for (const std::string& s : servers) {
    std::string host;
    int port = 0;
    const Status parsed = ParseHostPort(s, 1, &host, &port);
    if (!parsed.ok()) {
      *error = "server address " + parsed.message();
      return false;
    }
  }
  if (device_id.empty() || device_id.size() > 128) {
    *error = "device id must have 1 to 128 characters";
    return false;
  }
  if (!map.empty()) {
    const std::string bad_map = CheckMapName(map);
    if (!bad_map.empty()) {
      *error = bad_map;
      return false;
    }
  }
  for (const double v : {connect_timeout_s, backoff_initial_s, backoff_max_s, keepalive_s,
                         stream_timeout_s}) {
    if (!(v > 0.0) || !std::isfinite(v)) {
      *error = "link timeouts, backoff and keepalive must be finite and > 0";
      return false;
    }
  }
  if (max_buffered_steps < 1 || max_inbound < 1) {
    *error = "max_buffered_steps and max_inbound must be >= 1";
    return false;
  }
  return true;
}

struct DeviceLink::Stream {
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<v1::DeviceToServer, v1::ServerToDevice>> rw;
  // Guarded by the link's mutex.
  bool welcomed = false;
  int next_expected = 0;
  bool dead = false;
  SteadyClock::time_point last_heard = SteadyClock::now();
};

DeviceLink::DeviceLink(const DeviceLinkOptions& options) : options_(options) {
  std::string error;
  CHECK(options_.IsValid(&error)) << error;
}

DeviceLink::~DeviceLink() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
    // A Write blocked by a server that stopped reading must not hold up the join.
    if (active_ != nullptr) active_->context.TryCancel();
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void DeviceLink::Start() {
  CHECK(!thread_.joinable()) << "DeviceLink started twice";
  thread_ = std::thread(&DeviceLink::Run, this);
}

void DeviceLink::Push(const StepMessage& step) {
  v1::DeviceToServer message;
  ToProto(step, message.mutable_step());  // on the device thread: the copy is cheap
  {
    std::lock_guard<std::mutex> lock(mutex_);
    CHECK_EQ(step.step, next_step_) << "steps must be pushed in order";
    buffered_.emplace_back(step.step, std::move(message));
    if (static_cast<int>(push_times_.size()) < options_.max_buffered_steps) {
      push_times_.push_back(SteadyClock::now());
    }
    ++next_step_;
    ++stats_.steps_pushed;
    if (static_cast<int>(buffered_.size()) > options_.max_buffered_steps) {
      buffered_.pop_front();
    }
  }
  changed_.notify_all();
}

std::vector<Inbound> DeviceLink::TakeInbound() {
  std::lock_guard<std::mutex> lock(mutex_);
  std::vector<Inbound> out(std::make_move_iterator(inbound_.begin()),
                           std::make_move_iterator(inbound_.end()));
  inbound_.clear();
  return out;
}

void DeviceLink::Finish(double drain_s) {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    finishing_ = true;
    changed_.notify_all();
    // Until the server has read everything and ended the call: cancelling earlier
    // could drop the last steps still in the transport's buffers.
    // A link that has given up (refused, history truncated) has nothing to drain.
    changed_.wait_for(lock, Seconds(drain_s), [this] {
      return closed_ || stats_.refused || stats_.history_truncated;
    });
    stopping_ = true;
    if (active_ != nullptr) active_->context.TryCancel();
  }
  changed_.notify_all();
  if (thread_.joinable()) thread_.join();
}

bool DeviceLink::refused() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_.refused;
}

LinkStats DeviceLink::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

bool DeviceLink::WaitFor(double seconds) {
  std::unique_lock<std::mutex> lock(mutex_);
  return !changed_.wait_for(lock, Seconds(seconds), [this] { return stopping_; });
}

void DeviceLink::Run() {
  const int n = static_cast<int>(options_.servers.size());
  int index = AffinityIndex(options_.device_id, n);
  double backoff = options_.backoff_initial_s;
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      if (stopping_ || finished_) return;
      if (stats_.refused || stats_.history_truncated) {
        // Nothing a retry could fix: the device carries on alone (fixed-lag).
        changed_.wait(lock, [this] { return stopping_; });
        return;
      }
    }
    const int connections_before = stats().connections;
    const auto started = std::chrono::steady_clock::now();
    const bool full = RunStream(options_.servers[index]);
    if (stats().connections > connections_before) {
      // It was up: try the same address again first (behind a balancer, the server
      // that takes the session over), at once after a stream that lived (a drain's
      // hand-over: every step without a stream is a step without summaries), after
      // the shortest backoff after one that died at once (it must not spin).
      backoff = options_.backoff_initial_s;
      constexpr std::chrono::seconds kLived(1);
      if (std::chrono::steady_clock::now() - started < kLived && !WaitFor(backoff)) return;
      continue;
    }
    index = (index + 1) % n;  // fail over
    if (full) {
      // A full server frees a thread whenever a stream ends, and without a Hello the
      // oldest ends to make room (StreamGate): only a prompt retry finds one free
      // among a flood of streams that reopen at once (net_process_test.sh, stall).
      // The shortest backoff, not doubled: one attempt per 0.1 s costs a server
      // nothing.
      if (!WaitFor(options_.backoff_initial_s)) return;
      continue;
    }
    if (!WaitFor(backoff)) return;
    backoff = std::min(2.0 * backoff, options_.backoff_max_s);
  }
}

bool DeviceLink::RunStream(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxMessageBytes);
  args.SetMaxSendMessageSize(kMaxMessageBytes);
  // Our own loop retries and fails over; a channel per attempt, not shared with
  // earlier attempts' backoff state.
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, 1000);
  // Transport keepalive (a dead peer on a silent connection); the application's
  // Pings below bound the stream itself.
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  std::shared_ptr<grpc::ChannelCredentials> credentials;
  if (options_.tls_ca_pem.empty()) {
    credentials = grpc::InsecureChannelCredentials();
  } else {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = options_.tls_ca_pem;
    credentials = grpc::SslCredentials(ssl);
    if (!options_.tls_server_name.empty()) {
      args.SetSslTargetNameOverride(options_.tls_server_name);
    }
  }
  std::shared_ptr<grpc::Channel> channel = grpc::CreateCustomChannel(address, credentials, args);
  if (!channel->WaitForConnected(
          std::chrono::system_clock::now() +
          std::chrono::duration_cast<std::chrono::system_clock::duration>(
              std::chrono::duration<double>(options_.connect_timeout_s)))) {
    // With TLS, a server that answers on TCP but is never connected failed the
    // handshake (a wrong --tls_ca, a certificate for another name): say that.
    std::string problem = "cannot reach " + address;
    if (!options_.tls_ca_pem.empty()) {
      std::string host;
      int port = 0;
      if (ParseHostPort(address, 1, &host, &port).ok() &&
          TcpConnectProblem(host, port, options_.connect_timeout_s).empty()) {
        problem = "the TLS handshake with " + address + " failed (its certificate is not "
                  "signed by --tls_ca, or does not name " +
                  (options_.tls_server_name.empty() ? host : options_.tls_server_name) +
                  "): the server is reachable";
      }
    }
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.connect_failures;
    stats_.last_error = problem;
    return false;
  }
  std::unique_ptr<v1::Offload::Stub> stub = v1::Offload::NewStub(channel);
  Stream stream;
  // A load balancer in front of a fleet routes each device's stream by this header
  // (deploy/haproxy.cfg: balance hdr(csslam-device-id)); an id the server would refuse
  // (not a valid header value either) goes in the Hello only.
  if (CheckDeviceId(options_.device_id).empty()) {
    stream.context.AddMetadata("csslam-device-id", options_.device_id);
  }
  stream.rw = stub->Connect(&stream.context);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    active_ = &stream;
    if (stopping_) stream.context.TryCancel();
  }

  v1::DeviceToServer hello_message;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    v1::Hello* hello = hello_message.mutable_hello();
    hello->set_protocol_version(v1::PROTOCOL_VERSION_CURRENT);
    hello->set_device_id(options_.device_id);
    hello->set_token(options_.token);
    hello->set_map(options_.map);
    v1::DeviceConfig* config = hello->mutable_config();
    config->set_config(options_.config.config);
    config->set_variable_type(static_cast<std::int32_t>(options_.config.type));
    config->set_separator_size(options_.config.separator_size);
    config->set_server_iterations(options_.config.server_iterations);
    config->set_server_function_tolerance(options_.config.server_function_tolerance);
    hello->set_resume(welcomed_once_);
    hello->set_next_step(next_step_);
    hello->set_oldest_step_held(buffered_.empty() ? next_step_ : buffered_.front().first);
    if (last_summary_step_ >= 0) hello->set_last_summary_step(last_summary_step_);
  }
  bool ok = stream.rw->Write(hello_message);
  // A write fails only on a call that is over (the server ended it, or the transport
  // broke): its status is on the way and must not be replaced by our own cancel.
  bool write_failed = !ok;
  if (ok) {
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.bytes_up += static_cast<std::int64_t>(hello_message.ByteSizeLong());
  }
  // Started even when the Hello failed: it drains what the server sent before it ended
  // the call, so that Finish below never waits on unread messages.
  std::thread reader(&DeviceLink::ReadLoop, this, &stream);

  int send = 0;
  if (ok) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_for(lock, Seconds(options_.stream_timeout_s), [&] {
      return stream.welcomed || stream.dead || stopping_;
    });
    ok = stream.welcomed && !stream.dead && !stopping_;
    if (ok) {
      // Resynchronize: the session has every step before next_expected.
      send = stream.next_expected;
      const int oldest = buffered_.empty() ? next_step_ : buffered_.front().first;
      if (send > next_step_) {
        stats_.refused = true;
        stats_.last_error = "session at " + address + " expects step " + std::to_string(send) +
                            " but the device has produced only " + std::to_string(next_step_);
        ok = false;
      } else if (send < oldest) {
        stats_.history_truncated = true;
        // Steps the device let go of because a server had logged them, or because its
        // buffer was full: two different faults.
        stats_.last_error =
            send <= stats_.durable_through
                ? "server at " + address + " needs steps from " + std::to_string(send) +
                      ", which a server had acknowledged as logged (through step " +
                      std::to_string(stats_.durable_through) +
                      "), so the device no longer holds them: that server's log was lost or "
                      "cut (a damaged log, another --wal_dir)"
                : "server at " + address + " needs steps from " + std::to_string(send) +
                      " but the device holds them only from " + std::to_string(oldest) +
                      " (--max_buffered_steps was reached)";
        ok = false;
      }
      if (!ok) LOG(ERROR) << "device link: " << stats_.last_error;
    }
    if (ok) {
      ++stats_.connections;
      if (welcomed_once_) ++stats_.reconnects;
      stats_.last_error.clear();  // the link is up: an earlier fault is history
      welcomed_once_ = true;
      connected_ = true;
      LOG(INFO) << "device link: connected to " << address << ", resending from step "
                << send << " (" << next_step_ - send << " steps)";
    }
  }

  // The writer: steps in order from `send`, a Ping when idle, Bye at the end.
  auto last_write = SteadyClock::now();
  while (ok) {
    v1::DeviceToServer message;
    bool is_step = false;
    bool is_bye = false;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait_for(lock, Seconds(options_.keepalive_s), [&] {
        return stopping_ || stream.dead || send < next_step_ || finishing_;
      });
      if (stopping_ || stream.dead) break;
      const auto now = SteadyClock::now();
      if (now - stream.last_heard > Seconds(options_.stream_timeout_s)) {
        ++stats_.stream_timeouts;
        stats_.last_error = "nothing heard from " + address + " for " +
                            std::to_string(options_.stream_timeout_s) + " s";
        LOG(WARNING) << "device link: " << stats_.last_error;
        break;
      }
      if (send < next_step_) {
        const int oldest = buffered_.empty() ? next_step_ : buffered_.front().first;
        if (send < oldest) {  // evicted while we were sending (a long outage)
          stats_.history_truncated = true;
          stats_.last_error = "steps before " + std::to_string(oldest) +
                              " were forgotten before the server had them";
          LOG(ERROR) << "device link: " << stats_.last_error;
          break;
        }
        message = buffered_[send - oldest].second;
        is_step = true;
      } else if (finishing_) {
        message.mutable_bye();
        is_bye = true;
      } else if (now - last_write >= Seconds(options_.keepalive_s)) {
        message.mutable_ping();
      } else {
        continue;
      }
    }
    if (!stream.rw->Write(message)) {
      write_failed = true;
      break;
    }
    last_write = SteadyClock::now();
    std::unique_lock<std::mutex> lock(mutex_);
    stats_.bytes_up += static_cast<std::int64_t>(message.ByteSizeLong());
    if (is_step) {
      ++stats_.steps_sent;
      if (send <= sent_through_) ++stats_.steps_resent;
      sent_through_ = std::max(sent_through_, send);
      ++send;
    }
    if (is_bye) {
      finished_ = true;
      changed_.notify_all();
      lock.unlock();
      stream.rw->WritesDone();
      // Let the server read the rest and the Bye and end the call before we cancel.
      lock.lock();
      changed_.wait_for(lock, Seconds(options_.stream_timeout_s),
                        [&] { return stream.dead || stopping_; });
      closed_ = true;
      changed_.notify_all();
      break;
    }
  }
  connected_ = false;
  bool ended_by_server = false;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ended_by_server = stream.dead;
  }
  // A call the server has ended keeps the server's status (its reason) for Finish.
  if (!ended_by_server && !write_failed) stream.context.TryCancel();
  if (reader.joinable()) reader.join();
  const grpc::Status status = stream.rw->Finish();
  std::lock_guard<std::mutex> lock(mutex_);
  active_ = nullptr;
  // A full server is retried every backoff_initial_s (Run): said once, then every 50
  // attempts, not ten times a second.
  const bool full =
      !stream.welcomed && status.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED;
  full_attempts_ = full ? full_attempts_ + 1 : 0;
  // A refusal normally arrives as a Refusal message first; a server (or a proxy) that
  // only answers with the status is refused as well.
  if (!stats_.refused && (status.error_code() == grpc::StatusCode::UNAUTHENTICATED ||
                          status.error_code() == grpc::StatusCode::PERMISSION_DENIED)) {
    stats_.refused = true;
    stats_.last_error = "server refused: " + status.error_message();
    LOG(ERROR) << "device link: " << stats_.last_error;
  } else if (!stats_.refused && !stream.welcomed && !status.ok() && !stopping_ &&
             !status.error_message().empty()) {
    // Not admitted for now (the server's own trouble, e.g. it cannot create a log,
    // or the stream broke): the link retries with backoff.
    stats_.last_error = "server at " + address + " ended the stream before a welcome: " +
                        status.error_message();
    if (!full || full_attempts_ == 1 || full_attempts_ % 50 == 0) {
      LOG(WARNING) << "device link: " << stats_.last_error << " (retrying"
                   << (full_attempts_ > 1 ? ", attempt " + std::to_string(full_attempts_) : "")
                   << ")";
    }
  }
  changed_.notify_all();
  return full;
}

void DeviceLink::ReadLoop(Stream* stream) {
  v1::ServerToDevice message;
  while (stream->rw->Read(&message)) {
    const auto bytes = static_cast<std::int64_t>(message.ByteSizeLong());
    Inbound in;
    bool deliver = false;
    std::string refusal;
    // Decode outside the lock: a large summary takes a moment and Push must not wait.
    Status decoded = Status::Ok();
    if (message.has_summary()) {
      in.kind = Inbound::Kind::kSummary;
      in.cycle_time_s = message.summary().cycle_time_s();
      decoded = FromProto(message.summary().summary(), options_.limits, &in.summary);
      deliver = decoded.ok();
    } else if (message.has_loop_closure()) {
      in.kind = Inbound::Kind::kLoopClosure;
      in.build_time_s = message.loop_closure().build_time_s();
      decoded = FromProto(message.loop_closure(), options_.limits, &in.package);
      deliver = decoded.ok();
    }
    in.bytes = bytes;
    std::lock_guard<std::mutex> lock(mutex_);
    stream->last_heard = SteadyClock::now();
    stats_.bytes_down += bytes;
    if (deliver) {
      const int answered = in.kind == Inbound::Kind::kSummary ? in.summary.server_step
                                                                : in.package.step;
      if (answered >= 0 && answered < static_cast<int>(push_times_.size())) {
        in.age_s = std::chrono::duration<double>(stream->last_heard - push_times_[answered])
                       .count();
      }
    }
    if (!decoded.ok()) {
      ++stats_.decode_errors;
      stats_.last_error = decoded.message();
      LOG(WARNING) << "device link: refused a message: " << decoded.message();
    }
    switch (message.payload_case()) {
      case v1::ServerToDevice::kWelcome:
        if (message.welcome().protocol_version() != v1::PROTOCOL_VERSION_CURRENT) {
          stats_.refused = true;
          stats_.last_error = "server speaks protocol version " +
                              std::to_string(message.welcome().protocol_version()) +
                              ", this device " + std::to_string(v1::PROTOCOL_VERSION_CURRENT);
          LOG(ERROR) << "device link: " << stats_.last_error;
          stream->context.TryCancel();
        } else if (message.welcome().next_expected_step() < 0) {
          stats_.refused = true;
          stats_.last_error = "welcome with a negative next step";
          stream->context.TryCancel();
        } else {
          stream->welcomed = true;
          stream->next_expected = message.welcome().next_expected_step();
        }
        break;
      case v1::ServerToDevice::kAck:
        stats_.acked_through = message.ack().received_through();
        if (message.ack().durable()) {
          stats_.durable_through =
              std::max(stats_.durable_through, message.ack().received_through());
          while (!buffered_.empty() &&
                 buffered_.front().first <= message.ack().received_through()) {
            buffered_.pop_front();
          }
        }
        break;
      case v1::ServerToDevice::kSummary:
        ++stats_.summaries_received;
        stats_.summary_bytes += bytes;
        break;
      case v1::ServerToDevice::kLoopClosure:
        ++stats_.packages_received;
        break;
      case v1::ServerToDevice::kRefusal:
        stats_.refused = true;
        stats_.last_error = "server refused: " + message.refusal().reason();
        LOG(ERROR) << "device link: " << stats_.last_error;
        break;
      default:
        break;  // Ping, or a payload of a newer protocol: ignored
    }
    if (message.has_summary()) {
      // A summary the device will not see breaks what the server built after it: from
      // then on no Hello says a last summary (the server's record restarts at a resume).
      if (!deliver) summaries_lost_ = true;
      last_summary_step_ = summaries_lost_ ? -1 : in.summary.server_step;
    }
    if (deliver) {
      inbound_.push_back(std::move(in));
      if (static_cast<int>(inbound_.size()) > options_.max_inbound) {
        if (inbound_.front().kind == Inbound::Kind::kSummary) {
          summaries_lost_ = true;
          last_summary_step_ = -1;
        }
        inbound_.pop_front();
        ++stats_.inbound_dropped;
      }
    }
    changed_.notify_all();
  }
  std::lock_guard<std::mutex> lock(mutex_);
  stream->dead = true;
  changed_.notify_all();
}

}  // namespace csslam
