#ifndef CSSLAM_NET_DEVICE_LINK_H_
#define CSSLAM_NET_DEVICE_LINK_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "factors/variable_type.h"
#include "net/codec.h"
#include "offload/messages.h"

namespace csslam {

// What the server needs to build this device's session.
struct NetDeviceConfig {
  std::string config;  ///< configuration name (offload/configuration.h)
  VariableType type = VariableType::kPose2;
  int separator_size = 300;
  int server_iterations = 20;
  double server_function_tolerance = 1e-10;
};

struct DeviceLinkOptions {
  // HOST:PORT of each server. The device starts at index hash(device_id) % N (its
  // affinity, so it returns to its session) and fails over to the next address when
  // that one cannot be reached.
  std::vector<std::string> servers;
  std::string device_id;
  std::string token;  ///< its secret (csslam_server --tokens_file); "": none sent
  std::string map;    ///< the shared map it joins (csslam_device --map); "": its own session
  // TLS: the server's certificate chain is checked against these PEM root certificates
  // (the contents, not a path). "": a plain (insecure) channel.
  std::string tls_ca_pem;
  std::string tls_server_name;  ///< "": the host of the address; else the name to verify
  NetDeviceConfig config;
  double connect_timeout_s = 1.0;   ///< one connection attempt
  double backoff_initial_s = 0.1;   ///< wait after a failed attempt, doubled each time
  double backoff_max_s = 2.0;
  double keepalive_s = 0.5;         ///< a Ping when nothing was sent this long
  double stream_timeout_s = 5.0;    ///< nothing heard this long: the stream is dead
  // Steps kept for a resend (until durably acknowledged). Beyond it the oldest are
  // forgotten, and a server that needs them can no longer be given a gapless history.
  int max_buffered_steps = 10000;
  int max_inbound = 256;            ///< received messages waiting for the device thread
  CodecLimits limits;

  bool IsValid(std::string* error) const;
};

// One message from the server, decoded, for the device thread.
struct Inbound {
  enum class Kind { kSummary, kLoopClosure };
  Kind kind = Kind::kSummary;
  SummaryMessage summary;
  LoopClosurePackage package;
  double cycle_time_s = 0.0;  ///< summaries: the server's back-end time for it
  double build_time_s = 0.0;  ///< packages: the server's front-end time for it
  std::int64_t bytes = 0;     ///< its encoded size
  // Real seconds from pushing the step it answers (a summary's server step, a
  // package's step) to its arrival: the round trip, server time included. -1: unknown.
  double age_s = -1.0;
};

struct LinkStats {
  std::int64_t bytes_up = 0;    ///< serialized message bytes (gRPC/HTTP2 framing excluded)
  std::int64_t bytes_down = 0;
  std::int64_t summary_bytes = 0;  ///< of the summaries received
  int steps_pushed = 0;         ///< by the device
  int steps_sent = 0;           ///< on the wire, resends included
  int steps_resent = 0;
  int summaries_received = 0;
  int packages_received = 0;
  int decode_errors = 0;        ///< messages refused by the codec
  int inbound_dropped = 0;      ///< the device thread did not keep up
  int connections = 0;          ///< streams opened (welcomed)
  int reconnects = 0;           ///< connections after the first
  int connect_failures = 0;
  int stream_timeouts = 0;
  int acked_through = -1;       ///< the newest step the current session acknowledged
  int durable_through = -1;     ///< the newest step acknowledged durably (logged)
  bool history_truncated = false;  ///< a server needed steps no longer buffered
  // A server refused the device (token, version, configuration, a message): a
  // configuration error, not a link fault; the link then stops (last_error says why).
  bool refused = false;
  std::string last_error;
};

// The device's end of the link (gRPC client). The device thread only pushes steps and
// takes what has arrived; neither call waits on the network. A client thread of its
// own connects, resynchronizes (a Hello says which steps the device still holds; the
// Welcome says from which step the session needs them), streams steps up, reads
// summaries and packages down, sends keepalives, detects a dead stream and reconnects
// with backoff. Links no server code.
class DeviceLink {
 public:
  explicit DeviceLink(const DeviceLinkOptions& options);
  ~DeviceLink();
  DeviceLink(const DeviceLink&) = delete;
  DeviceLink& operator=(const DeviceLink&) = delete;

  void Start();
  // Steps must come in order 0, 1, 2, ...
  void Push(const StepMessage& step);
  // Everything received since the last call, in arrival order.
  std::vector<Inbound> TakeInbound();
  // Gives the link up to `drain_s` to send what is buffered and say goodbye (so the
  // server can free the session), then stops the client thread.
  void Finish(double drain_s);
  bool connected() const { return connected_.load(); }
  // A server refused the device; nothing a retry could fix (stats().last_error: why).
  bool refused() const;
  LinkStats stats() const;

 private:
  struct Stream;
  void Run();
  // One connection: returns when the stream ends (or the link stops); true when the
  // server ended it before a welcome as momentarily full (RESOURCE_EXHAUSTED: gRPC's
  // threads all taken, e.g. by streams that never say Hello).
  bool RunStream(const std::string& address);
  void ReadLoop(Stream* stream);
  bool WaitFor(double seconds);  // interruptible sleep; false when stopping

  const DeviceLinkOptions options_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::pair<int, v1::DeviceToServer>> buffered_;  // (step, message)
  int next_step_ = 0;          // the next step Push will take
  int sent_through_ = -1;      // the newest step ever written (resends are below it)
  // The server step of the last summary received, on any stream (-1: none): a resume's
  // Hello says it (Hello.last_summary_step; Session::Attach).
  int last_summary_step_ = -1;
  bool summaries_lost_ = false;  // a summary was refused or dropped before the device
  std::vector<std::chrono::steady_clock::time_point> push_times_;  // by step
  std::deque<Inbound> inbound_;
  LinkStats stats_;
  bool stopping_ = false;
  int full_attempts_ = 0;       // attempts in a row a full server ended (RunStream)
  bool finishing_ = false;
  bool finished_ = false;      // Bye sent
  bool closed_ = false;        // and the server ended the call (or we stopped waiting)
  bool welcomed_once_ = false;
  std::atomic<bool> connected_{false};
  Stream* active_ = nullptr;   // the stream being served, so that a stop can cancel it
  std::thread thread_;
};

// hash(device_id) % n: the address a device tries first (stable across runs).
int AffinityIndex(const std::string& device_id, int n);

}  // namespace csslam

#endif  // CSSLAM_NET_DEVICE_LINK_H_
