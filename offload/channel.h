#ifndef CSSLAM_OFFLOAD_CHANNEL_H_
#define CSSLAM_OFFLOAD_CHANNEL_H_

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

namespace csslam {

// One direction of the device-server link, as every runtime sees it (docs/concepts.md,
// "Time model"): the simulated runtime on its virtual clock, the threaded runtime on a
// real one, later a network runtime. Times are seconds on the runtime's clock; the
// channel never reads a clock itself, so the same class serves all of them.
template <typename Message>
class Channel {
 public:
  virtual ~Channel() = default;
  // Puts `m` on the link at `send_time_s`; it arrives at send_time_s + lag.
  virtual void Send(Message m, double send_time_s) = 0;
  // Takes every message that has arrived by `now_s`, in the order they were sent.
  virtual std::vector<Message> Receive(double now_s) = 0;
  // The arrival time of the oldest message in flight, if any.
  virtual std::optional<double> NextArrival() const = 0;
};

// A link with a constant lag. FIFO: a message never arrives before one sent earlier
// (if send times ever go backwards its arrival is held back to its predecessor's),
// so equal lags keep the order and the head of the queue is always the next arrival.
// Thread-safe: one sender and one receiver thread may use it concurrently; the mutex
// costs nothing measurable next to a solve, so the simulated runtime uses it too.
template <typename Message>
class DelayChannel final : public Channel<Message> {
 public:
  explicit DelayChannel(double lag_s) : lag_s_(lag_s) {}

  DelayChannel(const DelayChannel&) = delete;
  DelayChannel& operator=(const DelayChannel&) = delete;

  void Send(Message m, double send_time_s) override {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      // The same expression as the arrival the simulation always computed, so the
      // event order on the virtual clock is bit-for-bit unchanged.
      double arrival = send_time_s + lag_s_;
      if (!in_flight_.empty()) arrival = std::max(arrival, in_flight_.back().first);
      in_flight_.emplace_back(arrival, std::move(m));
    }
    changed_.notify_all();
  }

  std::vector<Message> Receive(double now_s) override {
    std::vector<Message> arrived;
    std::lock_guard<std::mutex> lock(mutex_);
    while (!in_flight_.empty() && in_flight_.front().first <= now_s) {
      arrived.push_back(std::move(in_flight_.front().second));
      in_flight_.pop_front();
    }
    return arrived;
  }

  std::optional<double> NextArrival() const override {
    std::lock_guard<std::mutex> lock(mutex_);
    if (in_flight_.empty()) return std::nullopt;
    return in_flight_.front().first;
  }

  double lag_s() const { return lag_s_; }

  // For receivers on a real clock (the threaded runtime), so they can sleep instead
  // of polling and still be woken promptly at shutdown. Closing does not drop the
  // messages in flight; Send after Close still enqueues (the sender owns its end).
  void Close() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      closed_ = true;
    }
    changed_.notify_all();
  }
  bool closed() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return closed_;
  }
  // Blocks until a message is in flight (returns true; it may not have arrived
  // yet: see NextArrival), the channel is closed or `deadline` passes (false).
  bool WaitForMessage(std::chrono::steady_clock::time_point deadline) {
    std::unique_lock<std::mutex> lock(mutex_);
    changed_.wait_until(lock, deadline, [this] { return !in_flight_.empty() || closed_; });
    return !in_flight_.empty();
  }
  // Blocks until the channel is closed (returns true) or `deadline` passes (false):
  // an interruptible sleep until a known arrival time.
  bool WaitForClose(std::chrono::steady_clock::time_point deadline) {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_until(lock, deadline, [this] { return closed_; });
  }

 private:
  const double lag_s_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  std::deque<std::pair<double, Message>> in_flight_;  // (arrival time, message)
  bool closed_ = false;
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_CHANNEL_H_
