#ifndef CSSLAM_NET_STREAM_GATE_H_
#define CSSLAM_NET_STREAM_GATE_H_

#include <chrono>
#include <list>
#include <map>
#include <mutex>
#include <set>
#include <string>

#include <grpcpp/grpcpp.h>

namespace csslam {

// Bounds what streams that never say Hello can hold (each holds a server thread): at
// most `max_streams` streams at once (not counting those already cancelled and on their
// way out); when that many are open, a new stream displaces the oldest one that has
// not been admitted yet (so a stranger's idle streams never lock a device out), or is
// refused when every stream is admitted. A stream not
// admitted within `hello_timeout_s` is cancelled (ExpireHellos). After CancelAll no
// stream is let in and every open one is cancelled.
class StreamGate {
 public:
  StreamGate(int max_streams, double hello_timeout_s);
  StreamGate(const StreamGate&) = delete;
  StreamGate& operator=(const StreamGate&) = delete;

  // A new stream: true when it may go on; false, with why, when it must end at once.
  bool Enter(grpc::ServerContext* context, std::string* why);
  // Its Hello was accepted: no deadline, never displaced.
  void Admit(grpc::ServerContext* context);
  // The stream's handler returns (after Enter returned true).
  void Leave(grpc::ServerContext* context);
  // Cancels the streams whose Hello deadline has passed by `now`; how many.
  int ExpireHellos(std::chrono::steady_clock::time_point now);
  void CancelAll();

  struct Counts {
    int open = 0;
    int waiting_for_hello = 0;
    long long displaced = 0;   ///< cancelled to make room for a newer stream
    long long refused = 0;     ///< every slot held by an admitted stream
    long long timed_out = 0;   ///< no Hello within the deadline
  };
  Counts counts() const;

 private:
  using Clock = std::chrono::steady_clock;
  struct Waiting {
    grpc::ServerContext* context;
    Clock::time_point deadline;
  };
  const int max_streams_;
  const Clock::duration hello_timeout_;
  mutable std::mutex mutex_;
  std::list<Waiting> waiting_;  // not admitted yet, oldest first
  std::map<grpc::ServerContext*, std::list<Waiting>::iterator> index_;
  std::set<grpc::ServerContext*> open_;  // every stream between Enter and Leave
  bool closed_ = false;
  Counts counts_;
};

}  // namespace csslam

#endif  // CSSLAM_NET_STREAM_GATE_H_
