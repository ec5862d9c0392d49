#include "net/session.h"

#include <algorithm>
#include <cstdint>
#include <limits>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include <glog/logging.h>

#include "net/codec.h"
#include "net/session_map.h"
#include "offload/device.h"  // kDefaultMemoryBoundWindows

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;

Server::KnownSummary KnownOf(const v1::ServerToDevice& message) {
  Server::KnownSummary known;
  const v1::Summary& summary = message.summary().summary();
  known.server_step = static_cast<int>(summary.server_step());
  known.separators.assign(summary.separators().begin(), summary.separators().end());
  return known;
}

}  // namespace

Session::Session(const v1::LogHeader& header, VariableType type,
                 const ServerOptions& server_options, const SessionOptions& options,
                 std::unique_ptr<StepLog> log)
    : header_(header),
      device_id_(header.device_id()),
      options_(options),
      early_loop_closure_(server_options.early_loop_closure),
      server_(type, server_options),
      record_decides_summaries_(server_.RecordDecidesSummaries()),
      device_window_(server_options.separator_size),
      log_(std::move(log)),
      validator_(type, StepLimits()) {
  CHECK_GE(options_.resent_summaries, 0);
  front_ = std::thread(&Session::FrontEnd, this);
  back_ = std::thread(&Session::BackEnd, this);
}

Session::~Session() { Stop(); }

void Session::Halt() {
  std::unique_lock<std::mutex> lock(mutex_);
  stopping_ = true;
  changed_.notify_all();
  changed_.wait(lock, [this] { return !cycling_; });
}

void Session::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  if (front_.joinable()) front_.join();
  if (back_.joinable()) back_.join();
}

Status Session::Accept(StepMessage step) {
  std::lock_guard<std::mutex> accept_lock(accept_mutex_);
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (step.step < next_expected_) {
      ++stats_.duplicate_steps;  // a resend of a step we have: counted once
      return Status::Ok();
    }
    if (step.step > next_expected_) {
      return Status::Error("device " + device_id_ + " sent step " + std::to_string(step.step) +
                           " but the session expects step " + std::to_string(next_expected_));
    }
    if (static_cast<int>(inbound_.size()) >= options_.max_inbound_steps) {
      return Status::Error("device " + device_id_ + " has " + std::to_string(inbound_.size()) +
                           " steps queued, the most a session holds");
    }
  }
  // Nothing the Server would crash on or misread gets past here (nor into the log).
  const Status valid = validator_.Check(step);
  if (!valid.ok()) return Status::Error("device " + device_id_ + ": " + valid.message());
  validator_.Accept(step);
  // Logged before it is acknowledged (and outside mutex_: the back end and the
  // stream's writer never wait on the disk). A failed append gives the log up: later
  // steps could not follow a missing one, so their acks are volatile and the device
  // keeps them for a resend.
  bool durable = false;
  bool log_failed = false;
  if (log_ != nullptr) {
    const Status logged = log_->Append(step);
    durable = logged.ok();
    log_failed = !logged.ok();
    if (log_failed) {
      LOG(ERROR) << "session " << device_id_ << ": write-ahead log given up at step "
                 << step.step << ": " << logged.message();
      log_.reset();
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (durable) ++stats_.logged_steps;
  if (log_failed) ++stats_.log_errors;
  const SteadyClock::time_point now = SteadyClock::now();
  // A restored session's first arrival has no step before it to time.
  step_gap_ = last_arrival_ == SteadyClock::time_point() ? SteadyClock::duration::zero()
                                                         : now - last_arrival_;
  last_arrival_ = now;
  ++next_expected_;
  ++stats_.steps_received;
  if (early_loop_closure_) {
    // A front end this far behind builds packages their summaries have long covered:
    // the oldest go first, so the queue stays bounded.
    if (static_cast<int>(package_queue_.size()) >= options_.max_inbound_steps) {
      package_queue_.pop_front();
      ++stats_.suppressed_packages;
    }
    package_queue_.push_back(step);
  }
  history_.push_back(step);
  inbound_.push_back(std::move(step));
  // One Ack stands for all before it: replace a queued one rather than pile them up.
  if (!outbound_.empty() && outbound_.back().message.has_ack()) outbound_.pop_back();
  v1::ServerToDevice ack;
  ack.mutable_ack()->set_received_through(next_expected_ - 1);
  ack.mutable_ack()->set_durable(durable);
  Enqueue(std::move(ack));
  changed_.notify_all();
  return Status::Ok();
}

Status Session::Restore(std::vector<StepMessage> steps, int* restored) {
  std::lock_guard<std::mutex> accept_lock(accept_mutex_);
  Status status = Status::Ok();
  for (size_t k = 0; k < steps.size(); ++k) {
    status = validator_.Check(steps[k]);
    if (!status.ok()) {
      steps.resize(k);
      break;
    }
    validator_.Accept(steps[k]);
  }
  *restored = static_cast<int>(steps.size());
  std::lock_guard<std::mutex> lock(mutex_);
  CHECK_EQ(next_expected_, 0) << "Restore after Accept";
  next_expected_ = static_cast<int>(steps.size());
  restored_until_ = next_expected_;
  restored_at_ = SteadyClock::now();
  catch_up_until_ = std::max(catch_up_until_, next_expected_);
  // The device is past these steps and has applied summaries of another server (or of
  // this one before a restart): none until it has resumed (Attach says where it is).
  if (next_expected_ > 0) {
    server_.DeviceResumed(next_expected_);
    chain_ = Chain::kUnknown;
    sent_.clear();
    record_restarting_ = true;
  }
  stats_.restored_steps = next_expected_;
  for (StepMessage& step : steps) {
    history_.push_back(step);
    inbound_.push_back(std::move(step));
  }
  changed_.notify_all();
  return status;
}

std::string Session::log_path() const {
  std::lock_guard<std::mutex> lock(accept_mutex_);
  return log_ == nullptr ? "" : log_->path();
}

void Session::ReleaseLog() {
  std::unique_ptr<StepLog> released;
  {
    std::lock_guard<std::mutex> lock(accept_mutex_);
    released = std::move(log_);
  }
}

PoseGraph Session::Estimate() const {
  const GraphProblem& problem = server_.problem();
  PoseGraph graph;
  for (const Key key : problem.Keys()) {
    graph.vertices[key] = Vertex{problem.Type(key), problem.Value(key)};
    if (problem.IsConstant(key)) graph.fixed.insert(key);
  }
  return graph;
}

std::vector<StepMessage> Session::Settle() {
  CHECK(!front_.joinable() && !back_.joinable()) << "a map exported before Stop";
  std::vector<StepMessage> history;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    for (StepMessage& step : inbound_) server_.Receive(step);
    inbound_.clear();
    history = history_;
  }
  if (server_.HasPendingSteps()) server_.RunCycle(nullptr, /*publish=*/false);
  return history;
}

Status Session::ExportMap(const std::string& dir) {
  const std::vector<StepMessage> history = Settle();
  return SaveSessionMap(dir, header_, history, Estimate());
}

Status Session::FormatMap(std::string* g2o, std::string* map) {
  const std::vector<StepMessage> history = Settle();
  return FormatSessionMap(header_, history, Estimate(), g2o, map);
}

void Session::Deliver(const v1::HandOver& undelivered) {
  std::lock_guard<std::mutex> lock(mutex_);
  // What the summaries were built after, and the newest of them (Attach).
  handover_pending_ = undelivered.has_previous_summary_step() &&
                      undelivered.previous_summary_step() >= -1;
  if (handover_pending_) {
    handover_after_ = undelivered.previous_summary_step();
    handover_previous_.server_step = undelivered.previous_summary_step();
    handover_previous_.separators.assign(undelivered.previous_summary_separators().begin(),
                                         undelivered.previous_summary_separators().end());
    handover_newest_ = handover_previous_;
  }
  // The last summaries it sent, if they are a chain ending with that one.
  handover_sent_.clear();
  if (handover_pending_ && undelivered.previous_summary_step() >= 0 &&
      options_.resent_summaries > 0) {
    int previous = -1;
    bool chain = undelivered.sent_summaries_size() > 0;
    for (const v1::ServerToDevice& message : undelivered.sent_summaries()) {
      const int step = message.has_summary()
                           ? static_cast<int>(message.summary().summary().server_step())
                           : -1;
      chain = chain && step > previous && step < next_expected_;
      previous = step;
    }
    if (chain && previous == undelivered.previous_summary_step()) {
      const int n = undelivered.sent_summaries_size();
      for (int i = std::max(0, n - options_.resent_summaries - 1); i < n; ++i) {
        handover_sent_.push_back(undelivered.sent_summaries(i));
      }
    }
  }
  for (const v1::ServerToDevice& message : undelivered.messages()) {
    // Only what a server builds from the steps this session has restored: anything
    // else was not built from this history.
    if (message.has_summary()) {
      const v1::Summary& summary = message.summary().summary();
      const int step = static_cast<int>(summary.server_step());
      if (step < 0 || step >= next_expected_ || step <= handover_newest_.server_step) {
        handover_pending_ = false;  // the chain has a hole: not known to fit
        continue;
      }
      delivered_through_ = std::max(delivered_through_, step);
      handover_newest_.server_step = step;
      handover_newest_.separators.assign(summary.separators().begin(),
                                         summary.separators().end());
    } else if (message.has_loop_closure()) {
      const int step = static_cast<int>(message.loop_closure().step());
      if (step < 0 || step >= next_expected_) continue;
    } else {
      continue;
    }
    Enqueue(message);
    ++stats_.delivered_for_previous_server;
  }
  changed_.notify_all();
}

v1::HandOver Session::Undelivered() const {
  std::lock_guard<std::mutex> lock(mutex_);
  v1::HandOver undelivered;
  for (const Outbound& out : outbound_) {
    if (out.message.has_summary() || out.message.has_loop_closure()) {
      *undelivered.add_messages() = out.message;
    }
  }
  // What they were built after (Attach). A hand-over not yet attached passes its own on.
  const Server::KnownSummary* after = nullptr;
  const std::deque<v1::ServerToDevice>* sent = nullptr;  // ... and the last sent
  if (handover_pending_) {
    after = &handover_previous_;
    sent = &handover_sent_;
  } else if (chain_ == Chain::kAfterSent) {
    after = &sent_summary_;
    sent = &sent_;
  }
  if (after != nullptr) {
    undelivered.set_previous_summary_step(after->server_step);
    for (const Key key : after->separators) undelivered.add_previous_summary_separators(key);
    for (const v1::ServerToDevice& message : *sent) *undelivered.add_sent_summaries() = message;
  } else if (chain_ == Chain::kAny) {
    undelivered.set_previous_summary_step(-1);
  }
  return undelivered;
}

int Session::next_expected_step() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return next_expected_;
}

SessionStats Session::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

void Session::SetCycleHookForTesting(std::function<void(int last_step)> hook) {
  std::lock_guard<std::mutex> lock(mutex_);
  cycle_hook_ = std::move(hook);
}

void Session::Enqueue(v1::ServerToDevice message) {
  Outbound out;
  out.due = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                     std::chrono::duration<double>(options_.link_delay_s));
  out.check_held = message.has_summary() && !record_decides_summaries_ &&
                   message.summary().summary().server_step() < held_check_until_;
  if (options_.summary_hold_steps > 0) {
    if (message.has_summary()) {
      out.hold_until = message.summary().summary().server_step() + options_.summary_hold_steps;
    } else if (message.has_loop_closure()) {
      out.hold_until = message.loop_closure().step() + options_.summary_hold_steps;
    }
  }
  out.message = std::move(message);
  outbound_.push_back(std::move(out));
  while (static_cast<int>(outbound_.size()) > options_.max_outbound) {
    auto victim = std::find_if(outbound_.begin(), outbound_.end(),
                               [](const Outbound& m) { return m.message.has_summary(); });
    if (victim == outbound_.end()) victim = outbound_.begin();
    outbound_.erase(victim);
    ++stats_.outbound_dropped;
  }
}

int Session::Attach(int device_next_step, std::optional<int> device_summary_step) {
  std::lock_guard<std::mutex> lock(mutex_);
  catch_up_until_ = std::max(catch_up_until_, device_next_step);
  if (!attached_) {
    resend_until_ = std::max(next_expected_, device_next_step);
    attached_at_ = SteadyClock::now();
  }
  attached_ = true;
  // A device that has produced nothing has received nothing: the record from its held
  // lists fits it.
  if (device_next_step == 0 && next_expected_ == 0) {
    chain_ = Chain::kAny;
    sent_.clear();
  }
  // Whether what is queued for the device fits it (see the header).
  const auto received = [&](int step) {
    return step == -1 || (device_summary_step.has_value() && *device_summary_step == step);
  };
  bool fits = false;
  std::string built_after = "unknown";  // for the log
  const int resent_before = stats_.summaries_resent;
  if (device_next_step > 0 && handover_pending_) {
    built_after = "the hand-over's " + std::to_string(*handover_after_);
    fits = received(*handover_after_);
    if (!fits && ResendAfter(device_summary_step, &handover_sent_)) {
      fits = true;
      handover_previous_ = KnownOf(handover_sent_.back());
    }
    if (fits) {
      chain_ = *handover_after_ == -1 ? Chain::kAny : Chain::kAfterSent;
      sent_summary_ = handover_previous_;
      sent_.clear();
      if (chain_ == Chain::kAfterSent) sent_.swap(handover_sent_);
      record_restarting_ = false;
      if (server_.DeviceResumed(device_next_step, handover_newest_)) {
        LOG(INFO) << "session " << device_id_ << ": resumed at step " << device_next_step
                  << ": the summaries handed over fit (built after " << *handover_after_
                  << (stats_.summaries_resent > resent_before
                          ? "; the device's last " + std::to_string(*device_summary_step) +
                                ", the " +
                                std::to_string(stats_.summaries_resent - resent_before) +
                                " sent after it go again"
                          : ", the device's last")
                  << "), kept; the record goes on from " << handover_newest_.server_step;
      }
    }
  } else if (device_next_step > 0 && chain_ == Chain::kAny) {
    fits = true;
  } else if (device_next_step > 0 && chain_ == Chain::kAfterSent) {
    built_after = std::to_string(sent_summary_.server_step);
    fits = received(sent_summary_.server_step);
    if (!fits && ResendAfter(device_summary_step, &sent_)) {
      fits = true;
      sent_summary_ = KnownOf(sent_.back());
      LOG(INFO) << "session " << device_id_ << ": resumed at step " << device_next_step
                << ": the device's last summary is " << *device_summary_step << ", the "
                << stats_.summaries_resent - resent_before
                << " sent after it go again, and what was queued is kept";
    }
  }
  handover_sent_.clear();
  if (device_next_step > 0) handover_pending_ = false;
  if (fits) {
    ++stats_.resumes_continued;
  } else if (device_next_step > 0 && server_.DeviceResumed(device_next_step)) {
    LOG(INFO) << "session " << device_id_ << ": resumed at step " << device_next_step
              << ": what was queued is not known to fit (built after " << built_after
              << ", the device's last "
              << (device_summary_step ? std::to_string(*device_summary_step) : "not said")
              << "), discarded; no summary before step "
              << static_cast<std::int64_t>(device_next_step) + 1;
    chain_ = Chain::kUnknown;
    sent_.clear();
    record_restarting_ = true;
    // Server::DeviceResumed: what was queued for the device before its Hello is built
    // on a record its held lists no longer confirm; the first summary after step
    // device_next_step + 1 supersedes it.
    resumed_from_ = std::max(resumed_from_, device_next_step < std::numeric_limits<int>::max()
                                                ? device_next_step + 1
                                                : device_next_step);
    delivered_through_ = -1;  // the previous server's summaries go with the rest
    for (auto it = outbound_.begin(); it != outbound_.end();) {
      if (it->message.has_summary()) {
        it = outbound_.erase(it);
        ++stats_.resume_discarded_summaries;
      } else {
        ++it;
      }
    }
  }
  if (device_next_step > 0 && !record_decides_summaries_) {
    held_check_until_ = std::max(held_check_until_, device_next_step);
    for (Outbound& out : outbound_) {
      if (out.message.has_summary() &&
          out.message.summary().summary().server_step() < held_check_until_) {
        out.check_held = true;
      }
    }
  }
  ++generation_;
  changed_.notify_all();
  return generation_;
}

bool Session::DeviceHolds(const v1::Summary& summary) const {
  if (history_.empty()) return true;
  const std::vector<Key>& newest = history_.back().held;
  std::set<Key> held(newest.begin(), newest.end());
  // The device's next two steps (each as large as its newest) at its memory bound.
  const int step_poses = static_cast<int>(history_.back().new_poses.size());
  const int bound = kDefaultMemoryBoundWindows * device_window_;
  if (static_cast<int>(held.size()) + 2 * step_poses > bound) {
    const int target = std::max(device_window_, bound * 9 / 10);
    const int gone = static_cast<int>(held.size()) + 2 * step_poses - target;
    std::map<Key, int> arrival;  // held keys by the step that brought them
    for (const StepMessage& step : history_) {
      for (const Key key : step.new_poses) {
        if (held.count(key) > 0) arrival.emplace(key, step.step);
      }
    }
    std::vector<std::pair<int, Key>> oldest;
    for (const Key key : held) {
      const auto it = arrival.find(key);
      oldest.emplace_back(it == arrival.end() ? -1 : it->second, key);
    }
    std::sort(oldest.begin(), oldest.end());
    for (int i = 0; i < gone && i < static_cast<int>(oldest.size()); ++i) {
      held.erase(oldest[i].second);
    }
  }
  held.insert(summary.reloaded().begin(), summary.reloaded().end());
  return std::all_of(summary.separators().begin(), summary.separators().end(),
                     [&](std::int64_t key) { return held.count(key) > 0; });
}

bool Session::ResendAfter(std::optional<int> device_summary_step,
                          std::deque<v1::ServerToDevice>* sent) {
  if (!device_summary_step.has_value()) return false;
  for (size_t i = 0; i + 1 < sent->size(); ++i) {
    if ((*sent)[i].summary().summary().server_step() != *device_summary_step) continue;
    // Before everything queued (all built after them), in the order they first went;
    // their steps are past, so no hold.
    std::vector<Outbound> again;
    for (size_t j = i + 1; j < sent->size(); ++j) {
      Outbound out;
      out.due = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                         std::chrono::duration<double>(options_.link_delay_s));
      out.message = (*sent)[j];
      again.push_back(std::move(out));
    }
    stats_.summaries_resent += static_cast<int>(again.size());
    outbound_.insert(outbound_.begin(), std::make_move_iterator(again.begin()),
                     std::make_move_iterator(again.end()));
    sent->erase(sent->begin() + static_cast<std::ptrdiff_t>(i) + 1, sent->end());
    return true;
  }
  return false;
}

bool Session::stopped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stopping_;
}

SteadyClock::time_point Session::ReleaseTime(const Outbound& m) const {
  if (m.check_held && next_expected_ < held_check_until_) return SteadyClock::time_point::max();
  if (m.hold_until > next_expected_) return SteadyClock::time_point::max();
  if (m.hold_until < next_expected_) return m.due;
  // Released by the newest step: half a step period after it, past the device's read.
  return std::max(m.due, last_arrival_ + step_gap_ / 2);
}

std::deque<Session::Outbound>::iterator Session::FirstDue(SteadyClock::time_point now) {
  // Held messages wait for the device's steps (an Accept notifies); the rest go in
  // order. Without summary_hold_steps this is the front, when its link delay is over.
  return std::find_if(outbound_.begin(), outbound_.end(),
                      [&](const Outbound& m) { return ReleaseTime(m) <= now; });
}

bool Session::PopOutbound(int generation, SteadyClock::time_point deadline,
                          v1::ServerToDevice* out) {
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stopping_ && generation == generation_) {
    const auto now = SteadyClock::now();
    const auto due = FirstDue(now);
    if (due != outbound_.end() && due->check_held &&
        !DeviceHolds(due->message.summary().summary())) {
      outbound_.erase(due);
      ++stats_.resume_outdated_summaries;
      continue;
    }
    if (due != outbound_.end()) {
      *out = std::move(due->message);
      outbound_.erase(due);
      if (out->has_summary() && chain_ != Chain::kUnknown) {
        if (chain_ != Chain::kAfterSent) sent_.clear();
        chain_ = Chain::kAfterSent;
        sent_summary_ = KnownOf(*out);
        if (options_.resent_summaries > 0) {
          sent_.push_back(*out);
          while (static_cast<int>(sent_.size()) > options_.resent_summaries + 1) {
            sent_.pop_front();
          }
        }
      }
      return true;
    }
    auto wake = deadline;
    for (const Outbound& m : outbound_) wake = std::min(wake, ReleaseTime(m));
    if (now >= deadline) return false;
    changed_.wait_until(lock, wake);
  }
  return false;
}

bool Session::CatchingUp(int step) const {
  return catch_up_until_ - step > options_.catch_up_lag_steps;
}

void Session::FrontEnd() {
  while (true) {
    StepMessage step;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      // A step after a restored history replayed in one cycle waits for that cycle:
      // built before it, its package would come from an empty graph (none at all).
      changed_.wait(lock, [this] {
        if (stopping_) return true;
        if (package_queue_.empty()) return false;
        return package_queue_.front().step < restored_until_ ||
               integrated_through_ >= restored_until_ - 1;
      });
      if (stopping_) return;
      step = std::move(package_queue_.front());
      package_queue_.pop_front();
      if (CatchingUp(step.step)) {
        ++stats_.suppressed_packages;  // an old history the device has moved past
        continue;
      }
    }
    // LoopClosurePackageFor runs while RunCycle runs on the back-end thread (offload/
    // server.h, "Threads"): the front end never waits behind a cycle, nor the back end
    // behind a package.
    const auto start = SteadyClock::now();
    const std::optional<LoopClosurePackage> package = server_.LoopClosurePackageFor(step);
    const double seconds = std::chrono::duration<double>(SteadyClock::now() - start).count();
    std::lock_guard<std::mutex> lock(mutex_);
    stats_.covered_packages_skipped = server_.covered_packages_skipped();
    if (!package.has_value()) continue;
    stats_.package_time_total_s += seconds;
    stats_.package_time_max_s = std::max(stats_.package_time_max_s, seconds);
    v1::ServerToDevice message;
    ToProto(*package, message.mutable_loop_closure());
    message.mutable_loop_closure()->set_build_time_s(seconds);
    Enqueue(std::move(message));
    ++stats_.packages;
    changed_.notify_all();
  }
}

void Session::BackEnd() {
  while (true) {
    int last_taken = -1;
    bool summarize = true;
    bool restore_cycle = false;
    std::function<void(int)> hook;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [this] { return stopping_ || !inbound_.empty(); });
      if (stopping_) return;
      const bool restoring = !restore_replayed_ && inbound_.front().step < restored_until_;
      if (restoring) {
        // The device's resend of the steps it took since the log's last (it follows
        // its Welcome at once, and may go past the step its Hello named: steps taken
        // while it connected) joins the replay: one cycle for all, rather than a
        // second one as long behind it. The resend is in once the Hello's steps are
        // and no step has come for kResendQuiet; never longer than
        // restore_resend_wait_s after the restore (a server restored at its start has
        // no device yet).
        constexpr auto kResendQuiet = std::chrono::milliseconds(30);
        const SteadyClock::time_point limit =
            restored_at_ + std::chrono::duration_cast<SteadyClock::duration>(
                               std::chrono::duration<double>(options_.restore_resend_wait_s));
        while (!stopping_) {
          const SteadyClock::time_point now = SteadyClock::now();
          if (now >= limit) break;
          if (attached_ && next_expected_ >= resend_until_) {
            const SteadyClock::time_point quiet =
                std::max(attached_at_, last_arrival_) + kResendQuiet;
            if (now >= quiet) break;
            changed_.wait_until(lock, std::min(limit, quiet));
          } else {
            changed_.wait_until(lock, limit);
          }
        }
        if (stopping_) return;
      }
      // A replay is fed in chunks, as it first came; otherwise a cycle takes every
      // step that has arrived.
      size_t take = inbound_.size();
      const int behind = catch_up_until_ - inbound_.front().step;
      // A fixed server time: the summary of step s is due at the device's step
      // s + summary_hold_steps. Steps that arrived together (a resend after a
      // reconnect, steps that came during a long cycle) are summarized one by one from
      // the first whose summary can still land on its step: one summary of them all
      // would leave the device without the earlier ones' at their steps, as no
      // undisturbed run would. The steps before it, late already, go in one cycle.
      const auto through_first_on_time = [this](size_t available) {
        if (options_.summary_hold_steps <= 0) return available;
        size_t late = 0;
        while (late < available &&
               inbound_[late].step + options_.summary_hold_steps <= next_expected_) {
          ++late;
        }
        return std::min(available, late + 1);
      };
      if (restoring) {
        // The restored history and the device's resend, all of it (with a hold:
        // through the first step whose summary can still land on its step): one
        // solve, and its summary as soon as it is done (the device is at most a few
        // steps past it).
        take = through_first_on_time(take);
        // The previous server's summaries (Deliver) cover the steps through
        // delivered_through_: the replay takes them all and the first they do not
        // cover if it is in, and summarizes only that one.
        size_t covered = 0;
        while (covered < inbound_.size() && inbound_[covered].step <= delivered_through_ + 1) {
          ++covered;
        }
        take = std::max(take, covered);
        restore_cycle = true;
        restore_replayed_ = true;
      } else if (behind > options_.catch_up_lag_steps) {
        const int chunk = std::max(options_.catch_up_chunk_steps, behind / 4);
        take = std::min(take, static_cast<size_t>(chunk));
        stats_.caught_up_steps += static_cast<int>(take);
      } else {
        take = through_first_on_time(take);
      }
      cycling_ = true;
      for (size_t i = 0; i < take; ++i) {
        last_taken = inbound_.front().step;
        server_.Receive(inbound_.front());
        inbound_.pop_front();
      }
      hook = cycle_hook_;
      // A catch-up chunk's summary would be suppressed below: do not compute it.
      summarize = !CatchingUp(last_taken);
      if (!summarize) {
        ++stats_.suppressed_summaries;
      } else if (last_taken <= delivered_through_) {
        summarize = false;  // the previous server's summary of that step goes instead
        ++stats_.superseded_by_delivered;
      }
    }
    if (hook) hook(last_taken);
    std::optional<SummaryMessage> summary;
    ServerCycleSummary cycle;
    const auto start = SteadyClock::now();
    {
      std::lock_guard<std::mutex> server_lock(server_mutex_);
      summary = server_.RunCycle(&cycle, /*publish=*/true, summarize);
    }
    const double seconds = std::chrono::duration<double>(SteadyClock::now() - start).count();
    v1::ServerToDevice message;
    if (summary.has_value()) {
      ToProto(*summary, message.mutable_summary()->mutable_summary());
      message.mutable_summary()->set_cycle_time_s(seconds);
    } else if (!cycle.error.empty()) {
      LOG(WARNING) << "session " << device_id_ << ": no summary: " << cycle.error;
    }
    std::lock_guard<std::mutex> lock(mutex_);
    ++stats_.cycles;
    integrated_through_ = std::max(integrated_through_, last_taken);
    if (restore_cycle) {
      stats_.restore_cycle_s = seconds;
      stats_.restore_cycle_steps = cycle.steps_integrated;
      stats_.restore_cycle_iterations = cycle.iterations;
      stats_.restore_cycle_solve_s = cycle.solve_time_s;
    }
    stats_.cycle_time_total_s += seconds;
    stats_.cycle_time_max_s = std::max(stats_.cycle_time_max_s, seconds);
    // The first summary the server returns after a resume that restarted its record
    // (older ones are below resumed_from_) was built on the restarted record: from now
    // on what is queued fits a device that received everything sent (Attach).
    if (summary.has_value() && record_restarting_ && summary->server_step >= resumed_from_) {
      record_restarting_ = false;
      chain_ = Chain::kAny;
      sent_.clear();
    }
    if (summary.has_value() && summary->server_step < resumed_from_) {
      ++stats_.resume_discarded_summaries;  // built before the device's resume was known
    } else if (summary.has_value() && summary->server_step <= delivered_through_) {
      ++stats_.superseded_by_delivered;  // the previous server's goes instead
    } else if (summary.has_value() && CatchingUp(summary->server_step)) {
      ++stats_.suppressed_summaries;  // the device moved past it during the cycle
    } else if (summary.has_value()) {
      Enqueue(std::move(message));
      ++stats_.summaries;
    }
    cycling_ = false;
    changed_.notify_all();
  }
}

}  // namespace csslam
