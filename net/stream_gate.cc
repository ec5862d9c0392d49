#include "net/stream_gate.h"

namespace csslam {

StreamGate::StreamGate(int max_streams, double hello_timeout_s)
    : max_streams_(max_streams),
      hello_timeout_(std::chrono::duration_cast<Clock::duration>(
          std::chrono::duration<double>(hello_timeout_s))) {}

bool StreamGate::Enter(grpc::ServerContext* context, std::string* why) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (closed_) {
    *why = "the server is shutting down";
    return false;
  }
  if (static_cast<int>(open_.size()) >= max_streams_) {
    if (waiting_.empty()) {
      ++counts_.refused;
      *why = "this server serves its maximum of " + std::to_string(max_streams_) +
             " streams (--max_streams)";
      return false;
    }
    // The oldest stream still without a Hello makes room; it counts until it leaves.
    Waiting oldest = waiting_.front();
    waiting_.pop_front();
    index_.erase(oldest.context);
    oldest.context->TryCancel();
    ++counts_.displaced;
  }
  open_.insert(context);
  waiting_.push_back({context, Clock::now() + hello_timeout_});
  index_[context] = std::prev(waiting_.end());
  return true;
}

void StreamGate::Admit(grpc::ServerContext* context) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = index_.find(context);
  if (it == index_.end()) return;
  waiting_.erase(it->second);
  index_.erase(it);
}

void StreamGate::Leave(grpc::ServerContext* context) {
  std::lock_guard<std::mutex> lock(mutex_);
  auto it = index_.find(context);
  if (it != index_.end()) {
    waiting_.erase(it->second);
    index_.erase(it);
  }
  open_.erase(context);
}

int StreamGate::ExpireHellos(Clock::time_point now) {
  std::lock_guard<std::mutex> lock(mutex_);
  int expired = 0;
  while (!waiting_.empty() && waiting_.front().deadline <= now) {
    waiting_.front().context->TryCancel();
    index_.erase(waiting_.front().context);
    waiting_.pop_front();
    ++expired;
  }
  counts_.timed_out += expired;
  return expired;
}

void StreamGate::CancelAll() {
  std::lock_guard<std::mutex> lock(mutex_);
  closed_ = true;
  for (grpc::ServerContext* context : open_) context->TryCancel();
  waiting_.clear();
  index_.clear();
}

StreamGate::Counts StreamGate::counts() const {
  std::lock_guard<std::mutex> lock(mutex_);
  Counts c = counts_;
  c.open = static_cast<int>(open_.size());
  c.waiting_for_hello = static_cast<int>(waiting_.size());
  return c;
}

}  // namespace csslam
