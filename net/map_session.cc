#include "net/map_session.h"

#include <algorithm>
#include <filesystem>
#include <optional>

#include <glog/logging.h>

#include "datasets/g2o_io.h"
#include "net/codec.h"
#include "net/durable_file.h"
#include "net/session_map.h"

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;

constexpr Key kMaxDeviceKey = Key{1} << MapServer::kDeviceKeyBits;

bool InRange(Key key) { return key >= 0 && key < kMaxDeviceKey; }

// What MapServer::Receive would refuse: a key of the member's own outside [0, 2^40).
Status CheckOwnKeys(const StepMessage& step, const std::string& where) {
  for (size_t i = 0; i < step.new_poses.size(); ++i) {
    if (!InRange(step.new_poses[i])) {
      return Status::Error(where + ".new_poses[" + std::to_string(i) + "]: key " +
                           std::to_string(step.new_poses[i]) + " outside [0, 2^40)");
    }
  }
  for (size_t i = 0; i < step.new_landmarks.size(); ++i) {
    if (!InRange(step.new_landmarks[i])) {
      return Status::Error(where + ".new_landmarks[" + std::to_string(i) + "]: key " +
                           std::to_string(step.new_landmarks[i]) + " outside [0, 2^40)");
    }
  }
  for (size_t i = 0; i < step.edges.size(); ++i) {
    const Edge& edge = step.edges[i];
    if (!InRange(edge.from) || !InRange(edge.to)) {
      return Status::Error(where + ".edges[" + std::to_string(i) + "] (" +
                           std::to_string(edge.from) + " -> " + std::to_string(edge.to) +
                           "): a key outside [0, 2^40) (a device names its own poses only)");
    }
  }
  return Status::Ok();
}

}  // namespace

MapSession::MapSession(const MapDefinition& definition, const v1::DeviceConfig& config,
                       VariableType type, const ServerOptions& server_options,
                       const SessionOptions& options)
    : definition_(definition),
      config_(config),
      type_(type),
      options_(options),
      early_loop_closure_(server_options.early_loop_closure),
      server_(type, static_cast<int>(definition.devices.size()), server_options),
      members_(definition.devices.size()) {
  for (const InterDeviceEdge& edge : definition_.edges) {
    const Status added = server_.AddInterDeviceEdge(edge);
    // MapTable checked the devices and the type was checked against the edges' own.
    CHECK(added.ok()) << added.message();
  }
  for (int m = 0; m < num_members(); ++m) {
    members_[m].validator = std::make_unique<StepValidator>(type, StepLimits());
    members_[m].validator->AllowForeignHeld([this, m](Key key) { return IsForeignPose(m, key); });
  }
  front_ = std::thread(&MapSession::FrontEnd, this);
  back_ = std::thread(&MapSession::BackEnd, this);
}

MapSession::~MapSession() { Stop(); }

void MapSession::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  changed_.notify_all();
  if (front_.joinable()) front_.join();
  if (back_.joinable()) back_.join();
}

bool MapSession::stopped() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stopping_;
}

v1::LogHeader MapSession::Header(int member) const {
  v1::LogHeader header;
  header.set_device_id(member_id(member));
  *header.mutable_config() = config_;
  header.set_map(definition_.name);
  return header;
}

void MapSession::SetLog(int member, std::unique_ptr<StepLog> log) {
  std::lock_guard<std::mutex> lock(accept_mutex_);
  members_.at(member).log = std::move(log);
}

bool MapSession::HasLog(int member) const {
  std::lock_guard<std::mutex> lock(accept_mutex_);
  return members_.at(member).log != nullptr;
}

std::string MapSession::log_path(int member) const {
  std::lock_guard<std::mutex> lock(accept_mutex_);
  const std::unique_ptr<StepLog>& log = members_.at(member).log;
  return log == nullptr ? "" : log->path();
}

void MapSession::ReleaseLogs() {
  std::vector<std::unique_ptr<StepLog>> released;
  std::lock_guard<std::mutex> lock(accept_mutex_);
  for (Member& member : members_) released.push_back(std::move(member.log));
}

bool MapSession::IsForeignPose(int member, Key key) const {
  if (key < kMaxDeviceKey) return false;
  const DeviceKey named = MapServer::DeviceKeyOf(key);
  const int owner = named.device - 1;  // MapServer::ForeignKey(owner, k)
  return owner >= 0 && owner < num_members() && owner != member &&
         members_[owner].validator->HasPose(named.key);
}

Status MapSession::Accept(int member, StepMessage step) {
  CHECK(member >= 0 && member < num_members());
  const std::string who = "map " + name() + " device " + member_id(member);
  std::lock_guard<std::mutex> accept_lock(accept_mutex_);
  Member& m = members_[member];
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (step.step < m.next_expected) {
      ++stats_.duplicate_steps;
      return Status::Ok();
    }
    if (step.step > m.next_expected) {
      return Status::Error(who + " sent step " + std::to_string(step.step) +
                           " but the map expects its step " + std::to_string(m.next_expected));
    }
    if (static_cast<int>(inbound_.size()) >= options_.max_inbound_steps) {
      return Status::Error(who + ": the map has " + std::to_string(inbound_.size()) +
                           " steps queued, the most it holds");
    }
  }
  const std::string where = "step " + std::to_string(step.step);
  Status valid = CheckOwnKeys(step, where);
  if (valid.ok()) valid = m.validator->Check(step);
  if (!valid.ok()) return Status::Error(who + ": " + valid.message());
  m.validator->Accept(step);
  bool durable = false;
  bool log_failed = false;
  if (m.log != nullptr) {
    const Status logged = m.log->Append(step);
    durable = logged.ok();
    log_failed = !logged.ok();
    if (log_failed) {
      LOG(ERROR) << who << ": write-ahead log given up at step " << step.step << ": "
                 << logged.message();
      m.log.reset();
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (durable) ++stats_.logged_steps;
  if (log_failed) ++stats_.log_errors;
  const SteadyClock::time_point now = SteadyClock::now();
  m.step_gap = m.last_arrival == SteadyClock::time_point() ? SteadyClock::duration::zero()
                                                           : now - m.last_arrival;
  m.last_arrival = now;
  ++m.next_expected;
  ++stats_.steps_received;
  if (early_loop_closure_) package_queue_.emplace_back(member, step);
  m.history.push_back(step);
  inbound_.emplace_back(member, std::move(step));
  // One Ack stands for all before it.
  if (!m.outbound.empty() && m.outbound.back().message.has_ack()) m.outbound.pop_back();
  v1::ServerToDevice ack;
  ack.mutable_ack()->set_received_through(m.next_expected - 1);
  ack.mutable_ack()->set_durable(durable);
  Enqueue(member, std::move(ack));
  changed_.notify_all();
  return Status::Ok();
}

Status MapSession::Restore(std::vector<std::vector<StepMessage>> steps,
                           std::vector<int>* restored) {
  CHECK_EQ(static_cast<int>(steps.size()), num_members());
  std::lock_guard<std::mutex> accept_lock(accept_mutex_);
  Status status = Status::Ok();
  restored->assign(num_members(), 0);
  // Step by step across members, as they first came (a member's held poses of
  // another member need that member's step first).
  size_t longest = 0;
  for (const auto& member_steps : steps) longest = std::max(longest, member_steps.size());
  std::vector<bool> ended(num_members(), false);
  std::vector<std::pair<int, StepMessage>> order;
  for (size_t k = 0; k < longest; ++k) {
    for (int m = 0; m < num_members(); ++m) {
      if (ended[m] || k >= steps[m].size()) continue;
      StepMessage& step = steps[m][k];
      Status valid = step.step == static_cast<int>(k)
                         ? CheckOwnKeys(step, "step " + std::to_string(k))
                         : Status::Error("step " + std::to_string(step.step) + " where step " +
                                         std::to_string(k) + " belongs");
      if (valid.ok()) valid = members_[m].validator->Check(step);
      if (!valid.ok()) {
        ended[m] = true;
        if (status.ok()) {
          status = Status::Error("map " + name() + " device " + member_id(m) + ": " +
                                 valid.message());
        }
        continue;
      }
      members_[m].validator->Accept(step);
      ++(*restored)[m];
      order.emplace_back(m, std::move(step));
    }
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (int m = 0; m < num_members(); ++m) {
    CHECK_EQ(members_[m].next_expected, 0) << "Restore after Accept";
    members_[m].next_expected = (*restored)[m];
    members_[m].catch_up_until = std::max(members_[m].catch_up_until, (*restored)[m]);
    stats_.restored_steps += (*restored)[m];
  }
  for (auto& [m, step] : order) {
    members_[m].history.push_back(step);
    inbound_.emplace_back(m, std::move(step));
  }
  changed_.notify_all();
  return status;
}

int MapSession::next_expected_step(int member) const {
  std::lock_guard<std::mutex> lock(mutex_);
  return members_.at(member).next_expected;
}

int MapSession::Attach(int member, int device_next_step) {
  std::lock_guard<std::mutex> lock(mutex_);
  Member& m = members_.at(member);
  m.catch_up_until = std::max(m.catch_up_until, device_next_step);
  ++m.generation;
  changed_.notify_all();
  return m.generation;
}

void MapSession::Enqueue(int member, v1::ServerToDevice message) {
  Member& m = members_[member];
  Outbound out;
  out.due = SteadyClock::now() + std::chrono::duration_cast<SteadyClock::duration>(
                                     std::chrono::duration<double>(options_.link_delay_s));
  out.message = std::move(message);
  m.outbound.push_back(std::move(out));
  while (static_cast<int>(m.outbound.size()) > options_.max_outbound) {
    auto victim = std::find_if(m.outbound.begin(), m.outbound.end(),
                               [](const Outbound& o) { return o.message.has_summary(); });
    if (victim == m.outbound.end()) victim = m.outbound.begin();
    m.outbound.erase(victim);
    ++stats_.outbound_dropped;
  }
}

bool MapSession::PopOutbound(int member, int generation, SteadyClock::time_point deadline,
                             v1::ServerToDevice* out) {
  std::unique_lock<std::mutex> lock(mutex_);
  Member& m = members_.at(member);
  while (!stopping_ && generation == m.generation) {
    const auto now = SteadyClock::now();
    if (!m.outbound.empty() && m.outbound.front().due <= now) {
      *out = std::move(m.outbound.front().message);
      m.outbound.pop_front();
      return true;
    }
    if (now >= deadline) return false;
    const auto wake = m.outbound.empty() ? deadline : std::min(deadline, m.outbound.front().due);
    changed_.wait_until(lock, wake);
  }
  return false;
}

bool MapSession::CatchingUp(int member, int step) const {
  return members_[member].catch_up_until - step > options_.catch_up_lag_steps;
}

void MapSession::FrontEnd() {
  while (true) {
    std::pair<int, StepMessage> item;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [this] { return stopping_ || !package_queue_.empty(); });
      if (stopping_) return;
      item = std::move(package_queue_.front());
      package_queue_.pop_front();
      if (CatchingUp(item.first, item.second.step)) {
        ++stats_.suppressed_packages;
        continue;
      }
    }
    const auto start = SteadyClock::now();
    const std::optional<LoopClosurePackage> package =
        server_.LoopClosurePackageFor(item.first, item.second);
    const double seconds = std::chrono::duration<double>(SteadyClock::now() - start).count();
    if (!package.has_value()) continue;
    v1::ServerToDevice message;
    ToProto(*package, message.mutable_loop_closure());
    message.mutable_loop_closure()->set_build_time_s(seconds);
    std::lock_guard<std::mutex> lock(mutex_);
    Enqueue(item.first, std::move(message));
    ++stats_.packages;
    changed_.notify_all();
  }
}

void MapSession::GatherMembers(std::unique_lock<std::mutex>* lock) {
  // The members stepping now, and the shortest half step period among them: a cycle
  // waits at most that long for the others' steps, so that it summarizes every member
  // (a member whose step a cycle lacks gets no summary from it: MapServer::RunCycle's
  // stepped_only), as when devices step together in the simulation.
  const SteadyClock::time_point now = SteadyClock::now();
  std::vector<int> stepping;
  SteadyClock::duration wait = std::chrono::milliseconds(50);
  for (int m = 0; m < num_members(); ++m) {
    const Member& member = members_[m];
    if (member.last_arrival == SteadyClock::time_point() ||
        now - member.last_arrival > std::chrono::seconds(1) ||
        member.step_gap == SteadyClock::duration::zero()) {
      continue;
    }
    stepping.push_back(m);
    wait = std::min(wait, member.step_gap / 2);
  }
  if (stepping.size() < 2) return;
  const auto all_queued = [&] {
    for (const int m : stepping) {
      const bool queued = std::any_of(inbound_.begin(), inbound_.end(),
                                      [m](const auto& item) { return item.first == m; });
      if (!queued) return false;
    }
    return true;
  };
  changed_.wait_until(*lock, now + wait, [&] { return stopping_ || all_queued(); });
}

void MapSession::BackEnd() {
  while (true) {
    {
      std::unique_lock<std::mutex> lock(mutex_);
      changed_.wait(lock, [this] { return stopping_ || !inbound_.empty(); });
      if (stopping_) return;
      GatherMembers(&lock);
      if (stopping_) return;
      // A replay (restored steps, a long resend) in chunks, as it first came: a quarter
      // of the replay left per cycle, at least catch_up_chunk_steps steps per member.
      size_t replay = 0;
      while (replay < inbound_.size() &&
             CatchingUp(inbound_[replay].first, inbound_[replay].second.step)) {
        ++replay;
      }
      size_t take = inbound_.size();
      if (replay > 0) {
        take = std::min(replay, std::max(static_cast<size_t>(options_.catch_up_chunk_steps) *
                                             members_.size(),
                                         replay / 4));
      }
      cycle_running_ = true;
      server_mutex_.lock();  // released after the cycle
      for (size_t i = 0; i < take; ++i) {
        const Status received = server_.Receive(inbound_.front().first, inbound_.front().second);
        // Accept and Restore checked what MapServer::Receive checks.
        CHECK(received.ok()) << received.message();
        inbound_.pop_front();
      }
    }
    MapCycleSummary cycle;
    const auto start = SteadyClock::now();
    // Only the members a step of which the cycle took: another's would repeat its
    // server step, and its device refuses that as stale.
    std::vector<std::pair<int, SummaryMessage>> summaries =
        server_.RunCycle(&cycle, /*publish=*/true, /*stepped_only=*/true);
    server_mutex_.unlock();
    const double seconds = std::chrono::duration<double>(SteadyClock::now() - start).count();
    std::lock_guard<std::mutex> lock(mutex_);
    cycle_running_ = false;
    ++stats_.cycles;
    stats_.ties += cycle.ties;
    stats_.inter_device_edges += cycle.inter_device_edges;
    stats_.cycle_time_total_s += seconds;
    stats_.cycle_time_max_s = std::max(stats_.cycle_time_max_s, seconds);
    for (auto& [member, summary] : summaries) {
      if (CatchingUp(member, summary.server_step)) {
        ++stats_.suppressed_summaries;
        continue;
      }
      v1::ServerToDevice message;
      ToProto(summary, message.mutable_summary()->mutable_summary());
      message.mutable_summary()->set_cycle_time_s(seconds);
      Enqueue(member, std::move(message));
      ++stats_.summaries;
    }
    changed_.notify_all();
  }
}

PoseGraph MapSession::JointMap(double wait_s) {
  {
    std::unique_lock<std::mutex> lock(mutex_);
    if (front_.joinable() || back_.joinable()) {
      // Running: the back end integrates what has arrived.
      changed_.wait_for(lock, std::chrono::duration<double>(wait_s),
                        [this] { return stopping_ || (inbound_.empty() && !cycle_running_); });
    } else {
      for (const auto& [member, step] : inbound_) {
        const Status received = server_.Receive(member, step);
        CHECK(received.ok()) << received.message();
      }
      inbound_.clear();
    }
  }
  std::lock_guard<std::mutex> server_lock(server_mutex_);
  if (!front_.joinable() && !back_.joinable() && server_.HasPendingSteps()) {
    server_.RunCycle(nullptr, /*publish=*/false);
  }
  return server_.JointMap();
}

Status MapSession::ExportMap(const std::string& dir, double wait_s) {
  const PoseGraph joint = JointMap(wait_s);
  const std::filesystem::path folder = std::filesystem::path(dir) / "maps" / name();
  std::error_code error;
  std::filesystem::create_directories(folder, error);
  if (error) return Status::Error("cannot create " + folder.string() + ": " + error.message());
  Status status = WriteFileDurably((folder / "joint.g2o").string(), G2oToString(joint));
  for (int m = 0; status.ok() && m < num_members(); ++m) {
    std::vector<StepMessage> history;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      history = members_[m].history;
    }
    if (history.empty()) continue;
    // The member's trajectory in its own frame (its first pose the identity, fixed).
    PoseGraph own;
    std::map<Key, Eigen::VectorXd> estimate;
    {
      std::lock_guard<std::mutex> server_lock(server_mutex_);
      estimate = server_.DeviceEstimate(m);
    }
    for (const auto& [key, value] : estimate) {
      const auto joint_vertex = joint.vertices.find(MapServer::MapKey(m, key));
      if (joint_vertex == joint.vertices.end()) continue;  // integrated after `joint`
      own.vertices[key] = Vertex{joint_vertex->second.type, value};
    }
    if (!history.front().new_poses.empty()) own.fixed.insert(history.front().new_poses.front());
    status = SaveSessionMap(folder.string(), Header(m), history, own);
  }
  return status;
}

MapSessionStats MapSession::stats() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stats_;
}

}  // namespace csslam
