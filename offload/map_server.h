#ifndef CSSLAM_OFFLOAD_MAP_SERVER_H_
#define CSSLAM_OFFLOAD_MAP_SERVER_H_

#include <atomic>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "base/status.h"
#include "datasets/multi_device.h"
#include "estimator/graph_problem.h"
#include "estimator/kept_system_solver.h"
#include "offload/messages.h"
#include "offload/server.h"

namespace csslam {

struct MapCycleSummary {
  int steps_integrated = 0;
  int inter_device_edges = 0;  ///< inter-device edges that entered this cycle
  int ties = 0;                ///< ... of which tied two devices' frames (re-anchoring)
  int iterations = 0;
  double final_cost = 0.0;
  double solve_time_s = 0.0;    ///< wall time of the joint solve
  double summary_time_s = 0.0;  ///< ... of all devices' summaries
  int summaries = 0;
  std::string error;  ///< the first device whose summary failed, and why
};

// The server of one shared map: several devices' histories in one problem, and each
// device's summary from all of it (docs/shared_maps.md).
//
// Keys: device d's key k is the map's MapKey(d, k) = d·2^40 + k (0 <= k < 2^40), so
// devices may reuse each other's ids; messages to a device carry its own keys only.
//
// Frames, by re-anchoring: a device's poses enter in its own frame (its first pose held
// constant: the gauge of its part of the map), and devices that no measurement ties
// form separate components of the problem, each with its own gauge. The first
// inter-device edge between two components moves the one whose lowest device index is
// the larger rigidly so that the edge holds exactly at its estimate, frees that
// component's gauge and merges the two: one joint problem from then on, in the frame of
// its lowest device (device 0's, once it is tied). Why not a frame-alignment variable
// per device: relative-pose factors cannot see a rigid motion of a whole component, so
// moving it costs nothing and changes no optimum, while an alignment variable would
// need a second form of every factor and leaves a free gauge direction per device
// until its first tie.
//
// Summaries: device d's summary is the marginal of everything the server holds outside
// d's separators (its own history, the inter-device edges and the other devices'
// trajectories of its component) onto d's boundary, in d's frame: formed with d's first
// pose as the gauge (the component's anchor freed for it; a pose graph's optimum is the
// same for every gauge, and its gradient is zero on every pose) and moved rigidly by the
// inverse of d's first pose (estimator/rigid_motion.h). Where that is the solve's own
// gauge (device 0, a device not yet tied, K = 1) the marginal comes from the system the
// cycle's solve has just linearized, as Server's; other devices' linearize their
// history afresh (MarginalizeSparse). Separators are chosen among d's own variables
// (temporal or spatial, as ServerOptions), so reloads bring d's own poses only.
// Sparsified as Server's (+s).
//
// Early loop closure (+lc): the front end's package for a device's step carries its
// factors that touch the device's own history and the inter-device edges the step
// brings (a new pose of the device and a pose of another device of its part of the
// map), the poses they reach in the device's frame and their prior P(Θlc | Zh) (the
// device's first pose the gauge), built from the front end's copy of the map as the
// last published cycle left it (Publish), as Server's are. Another device e's pose k
// carries the key ForeignKey(e, k) = (e + 1)·2^40 + k, never one of the device's own.
//
// Threads, as Server's: the front end (Receive, HasPendingSteps, LoopClosurePackageFor)
// may run on one thread while the back end (RunCycle, Publish) runs on another. Receive
// only queues the step under a short lock, and the front end builds packages from its
// own copy of the map, brought up to date (under the same lock) from what the back end
// last published. The other accessors (problem(), last_step(), Tied(), DeviceEstimate())
// belong to the back end's thread, or to any thread once both are idle.
class MapServer {
 public:
  static constexpr int kDeviceKeyBits = 40;
  static Key MapKey(int device, Key key) {
    return (static_cast<Key>(device) << kDeviceKeyBits) + key;
  }
  static DeviceKey DeviceKeyOf(Key map_key) {
    return DeviceKey{static_cast<int>(map_key >> kDeviceKeyBits),
                     map_key & ((Key{1} << kDeviceKeyBits) - 1)};
  }

  MapServer(VariableType type, int num_devices, const ServerOptions& options);
  static bool IsValidOptions(const ServerOptions& options, std::string* error);

  // An edge between two devices' poses (the map's inter-device measurements): it enters
  // the problem in the first cycle in which both poses exist. Fails on a device index
  // out of range, a key out of range or a type that is not the map's.
  Status AddInterDeviceEdge(const InterDeviceEdge& edge);
  // Caches device `device`'s step until the next cycle. Fails on a device index out of
  // range or a key outside [0, 2^40).
  Status Receive(int device, const StepMessage& step);
  bool HasPendingSteps() const {
    std::lock_guard<std::mutex> lock(exchange_mutex_);
    return !pending_.empty();
  }
  // One cycle: integrates the cached steps, enters the inter-device edges whose poses
  // exist (tying frames), solves the joint problem warm-started and summarizes for
  // every device that has poses. Returns (device, summary) pairs by device.
  // `publish`: hand the cycle's steps and estimate to the front end as soon as the
  // solve ends; false leaves that to Publish() (the simulation, at the cycle's end).
  // `stepped_only`: summarize only the devices a step of which the cycle integrated
  // (the network, where a cycle may hold one device's steps: another device's summary
  // would carry its last server step again, and a device refuses that as stale).
  std::vector<std::pair<int, SummaryMessage>> RunCycle(MapCycleSummary* cycle = nullptr,
                                                       bool publish = true,
                                                       bool stepped_only = false);
  // +lc, the front end: the package of device `device`'s step (none without such
  // factors, when its prior cannot be formed, or when a published cycle has integrated
  // the step already: its summary covers it).
  std::optional<LoopClosurePackage> LoopClosurePackageFor(int device, const StepMessage& step);
  void Publish();
  int covered_packages_skipped() const { return covered_packages_skipped_; }
  static Key ForeignKey(int device, Key key) { return MapKey(device + 1, key); }

  int num_devices() const { return static_cast<int>(devices_.size()); }
  bool early_loop_closure() const { return options_.early_loop_closure; }
  const GraphProblem& problem() const { return problem_; }
  // The last step of `device` integrated (-1: none).
  int last_step(int device) const { return devices_.at(device).last_step; }
  // Whether two devices' frames are tied (one component of the map).
  bool Tied(int a, int b) const { return component_.at(a) == component_.at(b); }
  // Device `device`'s variables (its own keys) in its own frame (relative to its first
  // pose).
  std::map<Key, Eigen::VectorXd> DeviceEstimate(int device) const;
  // The joint map: every variable under its map key at the server's estimate (each tied
  // component in the frame of its lowest device; the anchors fixed) and every factor
  // integrated, the inter-device edges included, in map keys.
  PoseGraph JointMap() const;

 private:
  struct DeviceState {
    std::vector<Key> arrival_order;  // map keys
    std::map<Key, int> arrival_step;
    std::set<Key> held;              // the device's variables as the server models them
    std::set<Key> last_separators;
    int last_summary_step = -1;
    int last_step = -1;
    Key first_pose = -1;  // map key; -1: no pose yet
  };

  void Integrate(int device, const StepMessage& step);
  // Adds device `device`'s step to `graph` and `state` (the back end's map or the front
  // end's copy); `factors` (may be null) gets the new factors' measurements.
  void AddStep(int device, const StepMessage& step, GraphProblem* graph, DeviceState* state,
               std::map<FactorId, Edge>* factors) const;
  void SyncFrontEnd();
  // A map key as device `device` names it: its own key, or ForeignKey.
  static Key KeyForDevice(int device, Key map_key);
  // ... and back: the map key of the key `key` device `device` names.
  static Key MapKeyOf(int device, Key key);
  // Enters the waiting inter-device edges whose poses both exist.
  void EnterInterDeviceEdges(MapCycleSummary* cycle);
  // Moves the component of `moving` (an anchor device) rigidly so that `edge` (map
  // keys) holds exactly, frees its gauge and merges it into `staying`'s component.
  void Tie(const Edge& edge, int staying, int moving);
  Status Summarize(int device, SummaryMessage* summary);
  // Drops from `history` (and its factors from `factors`) every connected part of it
  // that reaches no constant variable and meets at most one free separator: such a part
  // (another device's trajectory tied to one pose) can follow any value of that
  // separator rigidly at no cost, so its marginal is exactly zero,
  // while the Schur complement would return rounding noise of either sign for it.
  void DropUnanchoredPendants(const std::set<Key>& separators, std::vector<Key>* history,
                              std::set<FactorId>* factors) const;
  // The map key's variable in device `device`'s frame.
  Eigen::VectorXd InDeviceFrame(int device, Key key) const;
  Edge ToDeviceKeys(const Edge& edge) const;

  const VariableType type_;
  const ServerOptions options_;
  GraphProblem problem_;
  KeptSystemSolver solver_;
  std::vector<DeviceState> devices_;
  std::vector<int> component_;  // per device: the lowest device index of its component
  // Guards pending_ and the published_* members: what passes between the threads.
  mutable std::mutex exchange_mutex_;
  std::deque<std::pair<int, StepMessage>> pending_;
  std::vector<Edge> waiting_inter_device_;  // map keys, in the order given
  std::map<FactorId, Edge> edges_;          // every factor's measurement (map keys)
  std::vector<Edge> all_inter_device_;      // every inter-device edge given (map keys)

  // Early loop closure only: what a cycle integrated (back end), what it published, and
  // the front end's copy of the map.
  std::vector<std::pair<int, StepMessage>> integrated_;
  std::vector<Edge> entered_;
  std::vector<std::pair<int, StepMessage>> published_steps_;
  std::vector<Edge> published_edges_;
  std::vector<std::pair<Key, Eigen::VectorXd>> published_values_;
  std::vector<int> published_component_;
  struct FrontEnd {
    GraphProblem problem;
    std::vector<DeviceState> devices;
    std::vector<int> component;
  };
  FrontEnd front_;
  std::atomic<int> covered_packages_skipped_{0};
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_MAP_SERVER_H_
