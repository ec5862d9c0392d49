#include "offload/map_server.h"

#include <algorithm>
#include <chrono>
#include <iterator>

#include <glog/logging.h>

#include "datasets/pose_ops.h"
#include "estimator/initial_values.h"
#include "estimator/marginalization.h"
#include "estimator/rigid_motion.h"
#include "estimator/sparsification.h"
#include "offload/separators.h"

namespace csslam {

namespace {

constexpr Key kMaxDeviceKey = Key{1} << MapServer::kDeviceKeyBits;

bool InRange(Key key) { return key >= 0 && key < kMaxDeviceKey; }

KeptSystemSolverOptions SolverOptions(const ServerOptions& options) {
  KeptSystemSolverOptions solver;
  solver.max_iterations = options.max_iterations;
  solver.function_tolerance = options.function_tolerance;
  solver.initial_trust_region_radius = options.initial_trust_region_radius;
  return solver;
}

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

}  // namespace

bool MapServer::IsValidOptions(const ServerOptions& options, std::string* error) {
  return options.IsValid(error);
}

MapServer::MapServer(VariableType type, int num_devices, const ServerOptions& options)
    : type_(type), options_(options), solver_(SolverOptions(options)) {
  std::string error;
  CHECK(IsValidOptions(options_, &error)) << error;
  CHECK(IsPose(type));
  CHECK_GE(num_devices, 1);
  devices_.resize(num_devices);
  for (int d = 0; d < num_devices; ++d) component_.push_back(d);
  front_.devices.resize(num_devices);
  front_.component = component_;
}

Status MapServer::AddInterDeviceEdge(const InterDeviceEdge& inter) {
  for (const DeviceKey& end : {inter.from, inter.to}) {
    if (end.device < 0 || end.device >= num_devices()) {
      return Status::Error("inter-device edge names device " + std::to_string(end.device) +
                           " of a map of " + std::to_string(num_devices()));
    }
    if (!InRange(end.key)) {
      return Status::Error("inter-device edge names key " + std::to_string(end.key) +
                           " outside [0, 2^40)");
    }
  }
  if (inter.edge.kind != EdgeKind::kRelativePose || inter.edge.type != type_) {
    return Status::Error("an inter-device edge must be a relative pose edge of the map's type");
  }
  Edge edge = inter.edge;
  edge.from = MapKey(inter.from.device, inter.from.key);
  edge.to = MapKey(inter.to.device, inter.to.key);
  all_inter_device_.push_back(edge);
  waiting_inter_device_.push_back(std::move(edge));
  return Status::Ok();
}

Status MapServer::Receive(int device, const StepMessage& step) {
  if (device < 0 || device >= num_devices()) {
    return Status::Error("step from device " + std::to_string(device) + " of a map of " +
                         std::to_string(num_devices()));
  }
  const auto check = [](const std::vector<Key>& keys, const char* what) {
    for (const Key key : keys) {
      if (!InRange(key)) {
        return Status::Error(std::string(what) + " key " + std::to_string(key) +
                             " outside [0, 2^40)");
      }
    }
    return Status::Ok();
  };
  for (const auto& [keys, what] :
       {std::pair{&step.new_poses, "pose"}, std::pair{&step.new_landmarks, "landmark"}}) {
    const Status status = check(*keys, what);
    if (!status.ok()) return status;
  }
  // A device may hold other devices' poses (from loop-closure packages): ForeignKey.
  for (const Key key : step.held) {
    if (key < 0 || DeviceKeyOf(key).device > num_devices()) {
      return Status::Error("held key " + std::to_string(key) +
                           " is neither the device's own nor another device's");
    }
  }
  for (const Edge& edge : step.edges) {
    if (!InRange(edge.from) || !InRange(edge.to)) {
      return Status::Error("edge " + std::to_string(edge.from) + " -> " +
                           std::to_string(edge.to) + " has a key outside [0, 2^40)");
    }
  }
  std::lock_guard<std::mutex> lock(exchange_mutex_);
  pending_.emplace_back(device, step);
  return Status::Ok();
}

void MapServer::Integrate(int device, const StepMessage& message) {
  AddStep(device, message, &problem_, &devices_[device], &edges_);
  if (options_.early_loop_closure) integrated_.emplace_back(device, message);
}

void MapServer::AddStep(int device, const StepMessage& message, GraphProblem* graph,
                        DeviceState* state_pointer,
                        std::map<FactorId, Edge>* factors) const {
  GraphProblem& problem = *graph;
  DeviceState& state = *state_pointer;
  const auto map_keys = [device](const std::vector<Key>& keys) {
    std::vector<Key> out;
    out.reserve(keys.size());
    for (const Key key : keys) out.push_back(MapKey(device, key));
    return out;
  };
  // The step in map keys; its fallback values moved from the device's frame into the
  // map's (the device's frame is where its first pose is the identity).
  const Eigen::VectorXd frame =
      state.first_pose >= 0 ? problem.Value(state.first_pose) : IdentityPose(type_);
  Step step;
  step.index = message.step;
  step.new_poses = map_keys(message.new_poses);
  step.new_landmarks = map_keys(message.new_landmarks);
  for (const Eigen::VectorXd& value : message.file_values) {
    step.file_values.push_back(MoveRigidly(type_, type_, frame, value));
  }
  for (const Eigen::VectorXd& value : message.landmark_file_values) {
    step.landmark_file_values.push_back(
        MoveRigidly(type_, VariableType::kPoint3, frame, value));
  }
  for (const Edge& edge : message.edges) {
    Edge mapped = edge;
    mapped.from = MapKey(device, edge.from);
    mapped.to = MapKey(device, edge.to);
    step.edges.push_back(std::move(mapped));
  }
  const std::map<Key, Eigen::VectorXd> guesses = InitialGuesses(step, type_, problem);
  const size_t known = state.arrival_order.size();
  for (const Key key : step.new_poses) {
    if (problem.HasVariable(key)) continue;
    problem.AddVariable(key, type_, guesses.at(key));
    if (state.first_pose < 0) {
      state.first_pose = key;
      problem.SetConstant(key, true);  // the gauge of the device's own component
    }
    state.arrival_order.push_back(key);
  }
  for (const Key key : step.new_landmarks) {
    if (problem.HasVariable(key)) continue;
    problem.AddVariable(key, VariableType::kPoint3, guesses.at(key));
    state.arrival_order.push_back(key);
  }
  for (size_t i = known; i < state.arrival_order.size(); ++i) {
    state.arrival_step[state.arrival_order[i]] = message.step;
  }
  for (const Edge& edge : step.edges) {
    if (problem.HasVariable(edge.from) && problem.HasVariable(edge.to)) {
      const FactorId id = problem.AddEdge(edge);
      if (factors != nullptr) (*factors)[id] = edge;
    }
  }
  state.held.clear();
  for (const Key key : message.held) state.held.insert(MapKeyOf(device, key));
  state.last_step = std::max(state.last_step, message.step);
}

void MapServer::Tie(const Edge& edge, int staying, int moving) {
  // The moving component's endpoint where the edge puts it, given the staying one.
  const bool to_moves = component_[DeviceKeyOf(edge.to).device] == moving;
  const Key moved_key = to_moves ? edge.to : edge.from;
  const Eigen::VectorXd target =
      to_moves ? ComposePoses(type_, problem_.Value(edge.from), edge.measurement)
               : ComposePoses(type_, problem_.Value(edge.to),
                              InversePose(type_, edge.measurement));
  const Eigen::VectorXd correction =
      ComposePoses(type_, target, InversePose(type_, problem_.Value(moved_key)));
  for (int d = 0; d < num_devices(); ++d) {
    if (component_[d] != moving) continue;
    for (const Key key : devices_[d].arrival_order) {
      problem_.SetValue(key, MoveRigidly(type_, problem_.Type(key), correction,
                                         problem_.Value(key)));
    }
    component_[d] = staying;
  }
  problem_.SetConstant(devices_[moving].first_pose, false);
}

void MapServer::EnterInterDeviceEdges(MapCycleSummary* cycle) {
  std::vector<Edge> still_waiting;
  for (Edge& edge : waiting_inter_device_) {
    if (!problem_.HasVariable(edge.from) || !problem_.HasVariable(edge.to)) {
      still_waiting.push_back(std::move(edge));
      continue;
    }
    const int a = component_[DeviceKeyOf(edge.from).device];
    const int b = component_[DeviceKeyOf(edge.to).device];
    if (a != b) {
      Tie(edge, std::min(a, b), std::max(a, b));
      ++cycle->ties;
    }
    edges_[problem_.AddEdge(edge)] = edge;
    if (options_.early_loop_closure) entered_.push_back(edge);
    ++cycle->inter_device_edges;
  }
  waiting_inter_device_ = std::move(still_waiting);
}

std::vector<std::pair<int, SummaryMessage>> MapServer::RunCycle(MapCycleSummary* cycle,
                                                                 bool publish,
                                                                 bool stepped_only) {
  MapCycleSummary local;
  if (cycle == nullptr) cycle = &local;
  *cycle = MapCycleSummary();
  std::vector<std::pair<int, SummaryMessage>> summaries;
  std::deque<std::pair<int, StepMessage>> taken;
  {
    std::lock_guard<std::mutex> lock(exchange_mutex_);
    taken.swap(pending_);
  }
  if (taken.empty()) return summaries;
  std::set<int> stepped;
  for (const auto& [device, step] : taken) {
    Integrate(device, step);
    stepped.insert(device);
    ++cycle->steps_integrated;
  }
  EnterInterDeviceEdges(cycle);
  // A summary sent earlier may have made a device drop variables after it reported
  // them: model its drop rule (as Server does), so that reloads err on the side of more.
  for (const int d : stepped) {
    DeviceState& state = devices_[d];
    if (state.last_summary_step < 0) continue;
    for (auto it = state.held.begin(); it != state.held.end();) {
      const auto step = state.arrival_step.find(*it);
      const bool kept = state.last_separators.count(*it) > 0 ||
                        (step != state.arrival_step.end() &&
                         step->second > state.last_summary_step);
      it = kept ? std::next(it) : state.held.erase(it);
    }
    state.held.insert(state.last_separators.begin(), state.last_separators.end());
  }
  const auto solve_start = std::chrono::steady_clock::now();
  const KeptSystemSolverSummary solved = solver_.Solve(&problem_);
  cycle->iterations = solved.iterations;
  cycle->final_cost = solved.final_cost;
  cycle->solve_time_s = Seconds(solve_start);
  if (publish) Publish();

  const auto summary_start = std::chrono::steady_clock::now();
  for (int d = 0; d < num_devices(); ++d) {
    if (devices_[d].first_pose < 0) continue;
    if (stepped_only && stepped.count(d) == 0) continue;
    SummaryMessage summary;
    const Status status = Summarize(d, &summary);
    if (!status.ok()) {
      if (cycle->error.empty()) {
        cycle->error = "device " + std::to_string(d) + ": " + status.message();
      }
      LOG(WARNING) << "map server: no summary for device " << d << " this cycle: "
                   << status.message();
      continue;
    }
    DeviceState& state = devices_[d];
    state.last_summary_step = summary.server_step;
    state.last_separators.clear();
    for (const Key key : summary.separators) {
      state.last_separators.insert(MapKey(d, key));
      state.held.insert(MapKey(d, key));
    }
    summaries.emplace_back(d, std::move(summary));
    ++cycle->summaries;
  }
  cycle->summary_time_s = Seconds(summary_start);
  VLOG(1) << "map server cycle: " << cycle->steps_integrated << " steps, "
          << cycle->inter_device_edges << " inter-device edges (" << cycle->ties
          << " ties), " << cycle->iterations << " iterations, solve " << cycle->solve_time_s
          << " s, " << cycle->summaries << " summaries " << cycle->summary_time_s << " s";
  return summaries;
}

Eigen::VectorXd MapServer::InDeviceFrame(int device, Key key) const {
  const Eigen::VectorXd to_device =
      InversePose(type_, problem_.Value(devices_[device].first_pose));
  return MoveRigidly(type_, problem_.Type(key), to_device, problem_.Value(key));
}

Edge MapServer::ToDeviceKeys(const Edge& edge) const {
  Edge local = edge;
  local.from = DeviceKeyOf(edge.from).key;
  local.to = DeviceKeyOf(edge.to).key;
  return local;
}

std::map<Key, Eigen::VectorXd> MapServer::DeviceEstimate(int device) const {
  std::map<Key, Eigen::VectorXd> estimate;
  if (devices_.at(device).first_pose < 0) return estimate;
  for (const Key key : devices_[device].arrival_order) {
    estimate[DeviceKeyOf(key).key] = InDeviceFrame(device, key);
  }
  return estimate;
}

PoseGraph MapServer::JointMap() const {
  PoseGraph graph;
  for (const Key key : problem_.Keys()) {
    graph.vertices[key] = Vertex{problem_.Type(key), problem_.Value(key)};
    if (problem_.IsConstant(key)) graph.fixed.insert(key);
  }
  for (const auto& [id, edge] : edges_) graph.edges.push_back(edge);
  return graph;
}

void MapServer::DropUnanchoredPendants(const std::set<Key>& separators,
                                       std::vector<Key>* history,
                                       std::set<FactorId>* factors) const {
  // Union-find over the historic variables, joined by the factors among them.
  std::map<Key, int> index;
  for (const Key key : *history) index.emplace(key, static_cast<int>(index.size()));
  std::vector<int> parent(index.size());
  for (size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<int>(i);
  const auto find = [&parent](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (const FactorId id : *factors) {
    int first = -1;
    for (const Key k : problem_.FactorKeys(id)) {
      const auto it = index.find(k);
      if (it == index.end()) continue;
      if (first < 0) {
        first = find(it->second);
      } else {
        parent[find(it->second)] = first;
      }
    }
  }
  // Per component: whether it reaches a constant variable, and the free separators its
  // factors meet.
  std::vector<bool> anchored(index.size(), false);
  std::vector<std::set<Key>> links(index.size());  // the free separators it meets
  for (const auto& [key, i] : index) {
    if (problem_.IsConstant(key)) anchored[find(i)] = true;
  }
  for (const FactorId id : *factors) {
    int component = -1;
    for (const Key k : problem_.FactorKeys(id)) {
      const auto it = index.find(k);
      if (it != index.end()) component = find(it->second);
    }
    CHECK_GE(component, 0) << "a historic factor touches no historic variable";
    for (const Key k : problem_.FactorKeys(id)) {
      if (index.count(k) > 0) continue;
      if (problem_.IsConstant(k)) {
        anchored[component] = true;
      } else if (separators.count(k) > 0) {
        links[component].insert(k);
      }
    }
  }
  std::vector<Key> kept;
  for (const Key key : *history) {
    const int c = find(index.at(key));
    if (anchored[c] || links[c].size() > 1) kept.push_back(key);
  }
  if (kept.size() == history->size()) return;
  const std::set<Key> kept_set(kept.begin(), kept.end());
  for (auto it = factors->begin(); it != factors->end();) {
    bool keeps = false;
    for (const Key k : problem_.FactorKeys(*it)) keeps = keeps || kept_set.count(k) > 0;
    it = keeps ? std::next(it) : factors->erase(it);
  }
  *history = std::move(kept);
}

Status MapServer::Summarize(int device, SummaryMessage* summary) {
  DeviceState& state = devices_[device];
  summary->kind = options_.summary_kind;
  summary->server_step = state.last_step;
  // The device's own variables only: its separators are its own; spatial ones with
  // the device's chain since its previous summary, as Server's.
  const std::vector<Key> separators_map = SelectSeparators(
      problem_, state.arrival_order, options_.policy, options_.separator_size,
      PosesSinceLastSummary(problem_, state.arrival_order, state.arrival_step,
                            state.last_summary_step, options_.policy,
                            options_.separator_size));
  const std::set<Key> separators(separators_map.begin(), separators_map.end());
  for (const Key key : separators_map) {
    summary->separators.push_back(DeviceKeyOf(key).key);
    summary->separator_values.push_back(InDeviceFrame(device, key));
  }
  // Reloads: separators the device does not hold, with the factors among the
  // separators that touch them (the device's own: no inter-device edge joins two of
  // one device's poses).
  std::set<FactorId> reload_factors;
  for (const Key key : separators_map) {
    if (state.held.count(key) > 0) continue;
    summary->reloaded.push_back(DeviceKeyOf(key).key);
    for (const FactorId id : problem_.FactorsOf(key)) {
      const std::vector<Key>& keys = problem_.FactorKeys(id);
      if (separators.count(keys[0]) && separators.count(keys[1])) reload_factors.insert(id);
    }
  }
  for (const FactorId id : reload_factors) {
    summary->reloaded_edges.push_back(ToDeviceKeys(edges_.at(id)));
  }
  if (summary->kind == SummaryMessage::Kind::kBaseline) return Status::Ok();

  // The history: every variable of the device's component outside its separators, the
  // factors that touch one, and the boundary they reach.
  std::vector<Key> eliminate;
  std::set<FactorId> history_factors;
  for (int d = 0; d < num_devices(); ++d) {
    if (component_[d] != component_[device]) continue;
    for (const Key key : devices_[d].arrival_order) {
      if (separators.count(key) > 0) continue;
      eliminate.push_back(key);
      for (const FactorId id : problem_.FactorsOf(key)) history_factors.insert(id);
    }
  }
  if (eliminate.empty()) return Status::Ok();
  // The device's first pose is the gauge of its frame: held fixed for its marginal,
  // the component's own gauge freed meanwhile.
  const Key gauge = devices_[device].first_pose;
  const Key anchor = devices_[component_[device]].first_pose;
  const auto set_gauge = [&](Key constant, Key free) {
    problem_.SetConstant(free, false);
    problem_.SetConstant(constant, true);
  };
  if (anchor != gauge) set_gauge(gauge, anchor);
  DropUnanchoredPendants(separators, &eliminate, &history_factors);
  std::set<Key> touched_kept;
  for (const FactorId id : history_factors) {
    for (const Key k : problem_.FactorKeys(id)) touched_kept.insert(k);
  }
  std::vector<Key> free_eliminate, keep;
  for (const Key key : eliminate) {
    if (!problem_.IsConstant(key)) free_eliminate.push_back(key);
  }
  for (const Key key : touched_kept) {
    if (separators.count(key) > 0 && !problem_.IsConstant(key)) keep.push_back(key);
  }
  LinearizedMarginal marginal;
  Status status = Status::Ok();
  if (!keep.empty() && anchor == gauge) {
    // The cycle's gauge: the history's part of the system the solve has just
    // linearized, as Server::Summarize forms it (only the factors outside the history
    // are evaluated again, to take their part away).
    const std::vector<FactorId> all_factors = problem_.FactorIds();  // ascending
    std::vector<FactorId> excluded;
    std::set_difference(all_factors.begin(), all_factors.end(), history_factors.begin(),
                        history_factors.end(), std::back_inserter(excluded));
    status = solver_.Marginal(problem_, free_eliminate, keep, excluded, &marginal);
  } else if (!keep.empty()) {
    // Another gauge than the solve's: linearized afresh.
    status = MarginalizeSparse(
        problem_, std::vector<FactorId>(history_factors.begin(), history_factors.end()),
        free_eliminate, keep, &marginal);
  }
  if (anchor != gauge) set_gauge(anchor, gauge);
  if (!status.ok()) return status;
  if (marginal.empty()) return Status::Ok();
  if (!options_.include_linear_term) marginal.gradient.setZero();
  summary->marginal = MoveMarginalRigidly(
      type_, InversePose(type_, problem_.Value(gauge)), marginal);
  for (Key& key : summary->marginal.keys) key = DeviceKeyOf(key).key;
  if (!options_.sparsification) return Status::Ok();
  const Status sparsified =
      Sparsify(summary->marginal, SummarySparsificationMethod(options_, summary->marginal),
               SummarySparsification(options_, type_), &summary->sparse_priors);
  summary->marginal = LinearizedMarginal();
  if (!options_.sparse_linear_term) {
    for (LinearizedMarginal& piece : summary->sparse_priors) piece.gradient.setZero();
  }
  return sparsified;
}

Key MapServer::KeyForDevice(int device, Key map_key) {
  const DeviceKey owner = DeviceKeyOf(map_key);
  return owner.device == device ? owner.key : ForeignKey(owner.device, owner.key);
}

Key MapServer::MapKeyOf(int device, Key key) {
  const DeviceKey named = DeviceKeyOf(key);
  return named.device == 0 ? MapKey(device, key) : MapKey(named.device - 1, named.key);
}

void MapServer::Publish() {
  if (!options_.early_loop_closure) return;
  std::lock_guard<std::mutex> lock(exchange_mutex_);
  for (auto& step : integrated_) published_steps_.push_back(std::move(step));
  integrated_.clear();
  for (Edge& edge : entered_) published_edges_.push_back(std::move(edge));
  entered_.clear();
  published_values_.clear();
  for (const Key key : problem_.Keys()) published_values_.emplace_back(key, problem_.Value(key));
  published_component_ = component_;
}

void MapServer::SyncFrontEnd() {
  std::lock_guard<std::mutex> lock(exchange_mutex_);
  for (const auto& [device, step] : published_steps_) {
    AddStep(device, step, &front_.problem, &front_.devices[device], nullptr);
  }
  published_steps_.clear();
  for (const Edge& edge : published_edges_) front_.problem.AddEdge(edge);
  published_edges_.clear();
  for (const auto& [key, value] : published_values_) front_.problem.SetValue(key, value);
  published_values_.clear();
  if (!published_component_.empty()) front_.component = published_component_;
  // Each component's gauge: its lowest device's first pose.
  for (int d = 0; d < num_devices(); ++d) {
    const Key first = front_.devices[d].first_pose;
    if (first >= 0) front_.problem.SetConstant(first, front_.component[d] == d);
  }
}

std::optional<LoopClosurePackage> MapServer::LoopClosurePackageFor(int device,
                                                                   const StepMessage& step) {
  if (!options_.early_loop_closure || device < 0 || device >= num_devices()) {
    return std::nullopt;
  }
  SyncFrontEnd();
  const DeviceState& state = front_.devices[device];
  if (step.step <= state.last_step) {
    ++covered_packages_skipped_;
    return std::nullopt;
  }
  if (state.first_pose < 0) return std::nullopt;  // no history of this device yet
  GraphProblem& graph = front_.problem;
  std::set<Key> held, new_poses;
  for (const Key key : step.held) held.insert(MapKeyOf(device, key));
  for (const Key key : step.new_poses) new_poses.insert(MapKey(device, key));
  std::vector<Edge> edges;  // map keys
  std::set<Key> lc_variables;
  // The step's own factors that touch the device's history ...
  for (const Edge& own : step.edges) {
    Edge edge = own;
    edge.from = MapKey(device, own.from);
    edge.to = MapKey(device, own.to);
    bool touches_history = false;
    for (const Key key : {edge.from, edge.to}) {
      if (held.count(key) == 0 && graph.HasVariable(key)) {
        lc_variables.insert(key);
        touches_history = true;
      }
    }
    if (touches_history) edges.push_back(std::move(edge));
  }
  // ... and the inter-device edges the step brings: a new pose of the device and a pose
  // of another device in its part of the map.
  for (const Edge& edge : all_inter_device_) {
    for (const auto& [mine, other] : {std::pair{edge.from, edge.to}, std::pair{edge.to, edge.from}}) {
      const int owner = DeviceKeyOf(other).device;
      if (new_poses.count(mine) > 0 && owner != device && graph.HasVariable(other) &&
          front_.component[owner] == front_.component[device]) {
        edges.push_back(edge);
        lc_variables.insert(other);
      }
    }
  }
  if (edges.empty()) return std::nullopt;
  // P(Θlc | Zh) in the device's frame: the history (everything of its part of the map
  // that it does not hold) marginalized onto Θlc alone, the device's first pose the
  // gauge.
  std::set<FactorId> factors;
  std::set<Key> touched;
  for (int d = 0; d < num_devices(); ++d) {
    if (front_.component[d] != front_.component[device]) continue;
    for (const Key key : front_.devices[d].arrival_order) {
      if (held.count(key) > 0) continue;
      for (const FactorId id : graph.FactorsOf(key)) {
        if (factors.insert(id).second) {
          for (const Key k : graph.FactorKeys(id)) touched.insert(k);
        }
      }
    }
  }
  const Key gauge = state.first_pose;
  const Key anchor = front_.devices[front_.component[device]].first_pose;
  if (anchor != gauge) {
    graph.SetConstant(anchor, false);
    graph.SetConstant(gauge, true);
  }
  std::vector<Key> eliminate;
  for (const Key key : touched) {
    if (lc_variables.count(key) == 0) eliminate.push_back(key);
  }
  LoopClosurePackage package;
  package.step = step.step;
  const Status status = MarginalizeThroughCovariance(
      graph, std::vector<FactorId>(factors.begin(), factors.end()), eliminate,
      std::vector<Key>(lc_variables.begin(), lc_variables.end()), &package.prior);
  if (anchor != gauge) {
    graph.SetConstant(gauge, false);
    graph.SetConstant(anchor, true);
  }
  if (!status.ok()) {
    LOG(WARNING) << "map server: no loop-closure package for device " << device << " step "
                 << step.step << ": " << status.message();
    return std::nullopt;
  }
  // Centred at the server's estimate, as Server's packages (ServerOptions).
  if (!options_.loop_closure_prior_linear_term) package.prior.gradient.setZero();
  const Eigen::VectorXd to_device = InversePose(type_, graph.Value(gauge));
  package.prior = MoveMarginalRigidly(type_, to_device, package.prior);
  for (Key& key : package.prior.keys) {
    const Key map_key = key;
    package.variables.push_back(KeyForDevice(device, map_key));
    package.values.push_back(MoveRigidly(type_, graph.Type(map_key), to_device,
                                         graph.Value(map_key)));
    key = KeyForDevice(device, map_key);
  }
  // A constant Θlc (the device's gauge) has no tangent block in the prior: its value.
  for (const Key key : lc_variables) {
    if (key == gauge) {
      package.variables.push_back(KeyForDevice(device, key));
      package.values.push_back(IdentityPose(type_));
    }
  }
  for (const Edge& edge : edges) {
    Edge local = edge;
    local.from = KeyForDevice(device, edge.from);
    local.to = KeyForDevice(device, edge.to);
    package.edges.push_back(std::move(local));
  }
  return package;
}

}  // namespace csslam
