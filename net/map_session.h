#ifndef CSSLAM_NET_MAP_SESSION_H_
#define CSSLAM_NET_MAP_SESSION_H_

#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "base/status.h"
#include "net/map_table.h"
#include "net/proto/csslam.pb.h"
#include "net/session.h"
#include "net/step_log.h"
#include "net/step_validator.h"
#include "offload/map_server.h"

namespace csslam {

struct MapSessionStats {
  int steps_received = 0;   ///< over all members
  int duplicate_steps = 0;  ///< resent steps the map already had (ignored)
  int cycles = 0;
  int summaries = 0;
  int packages = 0;
  int outbound_dropped = 0;
  int suppressed_summaries = 0;  ///< of a replay the member has moved past
  int suppressed_packages = 0;
  int restored_steps = 0;  ///< from the members' write-ahead logs, at start
  int logged_steps = 0;
  int log_errors = 0;
  int ties = 0;                ///< frames tied by inter-device edges
  int inter_device_edges = 0;  ///< that entered the map
  double cycle_time_total_s = 0.0;
  double cycle_time_max_s = 0.0;
};

// One shared map on the network (docs/shared_maps.md, "On the network"): the members'
// steps in one MapServer, with a back-end thread (cycles: every step that has arrived,
// each member's summary queued to it) and a front-end thread (+lc packages), as
// Session's. Each member has its own step order, validator, write-ahead log (its steps
// only; the map is the members' logs together with the map's inter-device edges) and
// queue down, so a slow member's link stalls no other member. A member's messages carry
// its own keys only (MapServer), and a step can only add to its own member's history:
// Accept takes the member's index from the server's admission, never from the step.
// A member that leaves (goodbye, idle) keeps its trajectory in the map.
class MapSession {
 public:
  // `definition`: the map's members and inter-device edges; `config`: the configuration
  // every member runs (logged in each member's header).
  MapSession(const MapDefinition& definition, const v1::DeviceConfig& config, VariableType type,
             const ServerOptions& server_options, const SessionOptions& options);
  ~MapSession();  // Stop()
  MapSession(const MapSession&) = delete;
  MapSession& operator=(const MapSession&) = delete;

  const std::string& name() const { return definition_.name; }
  int num_members() const { return static_cast<int>(definition_.devices.size()); }
  const std::string& member_id(int member) const { return definition_.devices.at(member); }
  const v1::DeviceConfig& config() const { return config_; }
  // The log header of a member: its id, the map's configuration and name.
  v1::LogHeader Header(int member) const;

  // Gives member `member` its write-ahead log (before its first Accept; null: none).
  void SetLog(int member, std::unique_ptr<StepLog> log);
  bool HasLog(int member) const;
  std::string log_path(int member) const;
  // Gives every member's log up (after Stop and the export).
  void ReleaseLogs();
  // A step of member `member`, as Session::Accept: in order (a resend is ignored, a gap
  // is an error), checked (StepValidator; keys in [0, 2^40); held keys the member's own
  // or poses of the map's other members), logged before its Ack. Errors name the
  // member and the field.
  Status Accept(int member, StepMessage step);
  // Before any Accept: every member's restored steps (`steps[m]`, from its log), fed
  // step by step across members, in catch-up chunks, their summaries not sent. The
  // first step of a member that fails the checks ends that member's restore there
  // (`restored[m]` steps taken; the error names it).
  Status Restore(std::vector<std::vector<StepMessage>> steps, std::vector<int>* restored);
  int next_expected_step(int member) const;
  // A new stream of member `member` takes over its messages down; returns its generation.
  int Attach(int member, int device_next_step);
  // As Session::PopOutbound, for member `member`'s stream of generation `generation`.
  bool PopOutbound(int member, int generation, std::chrono::steady_clock::time_point deadline,
                   v1::ServerToDevice* out);
  bool stopped() const;
  // Stops and joins both threads (a running cycle is finished first).
  void Stop();
  // Writes the joint map under
  // DIR/maps/NAME/ (durably): joint.g2o (every variable in map keys, d·2^40 + k, at the
  // server's estimate, every factor, the inter-device edges included) and, per member
  // with steps, DEVICE_ID.g2o and DEVICE_ID.map (net/session_map.h: its trajectory in
  // its own frame, its steps). After Stop it first integrates the queued steps (one
  // cycle); while the map runs it waits (at most `wait_s`) for the steps that have
  // arrived to be integrated, then writes the map as the last cycle left it.
  Status ExportMap(const std::string& dir, double wait_s = 10.0);
  // The joint map as ExportMap's joint.g2o holds it (the same settling).
  PoseGraph JointMap(double wait_s = 10.0);

  MapSessionStats stats() const;

 private:
  struct Outbound {
    std::chrono::steady_clock::time_point due;
    v1::ServerToDevice message;
  };
  struct Member {
    std::unique_ptr<StepLog> log;  // guarded by accept_mutex_
    std::unique_ptr<StepValidator> validator;  // guarded by accept_mutex_
    // Below: guarded by mutex_.
    std::vector<StepMessage> history;  // every accepted step, for ExportMap
    int next_expected = 0;
    int catch_up_until = 0;  // steps before it are a replay
    std::deque<Outbound> outbound;
    int generation = 0;
    std::chrono::steady_clock::time_point last_arrival;  // of its newest step
    std::chrono::steady_clock::duration step_gap{};      // between its last two steps
  };
  // The back end's wait for the members stepping together (BackEnd): until every
  // member that sent a step within the last second has one queued, or half the
  // shortest step period among them (at most 50 ms) has passed.
  void GatherMembers(std::unique_lock<std::mutex>* lock);

  void FrontEnd();
  void BackEnd();
  bool CatchingUp(int member, int step) const;              // mutex_ held
  void Enqueue(int member, v1::ServerToDevice message);      // mutex_ held
  // Whether `key` names a pose of another member than `member` that the map has
  // (MapServer::ForeignKey). accept_mutex_ held.
  bool IsForeignPose(int member, Key key) const;

  const MapDefinition definition_;
  const v1::DeviceConfig config_;
  const VariableType type_;
  const SessionOptions options_;
  const bool early_loop_closure_;
  MapServer server_;

  mutable std::mutex accept_mutex_;  // serializes Accept and Restore
  mutable std::mutex mutex_;         // the members' queues, inbound_, stats_
  std::condition_variable changed_;
  std::vector<Member> members_;
  std::deque<std::pair<int, StepMessage>> inbound_;        // not yet given to a cycle
  std::deque<std::pair<int, StepMessage>> package_queue_;  // not yet seen by the front end
  bool stopping_ = false;
  bool cycle_running_ = false;  // the back end has taken steps and not finished their cycle
  // Held by the back end over Receive and RunCycle, and by whoever reads the map.
  std::mutex server_mutex_;
  MapSessionStats stats_;
  std::thread front_;
  std::thread back_;
};

}  // namespace csslam

#endif  // CSSLAM_NET_MAP_SESSION_H_
