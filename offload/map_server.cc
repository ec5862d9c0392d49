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
  if (!options.IsValid(error)) return false;
  if (options.early_loop_closure) {
    *error = "a shared map sends no early loop-closure packages (+lc)";
    return false;
  }
  return true;
}

MapServer::MapServer(VariableType type, int num_devices, const ServerOptions& options)
    : type_(type), options_(options), solver_(SolverOptions(options)) {
  std::string error;
  CHECK(IsValidOptions(options_, &error)) << error;
  CHECK(IsPose(type));
  CHECK_GE(num_devices, 1);
  devices_.resize(num_devices);
  for (int d = 0; d < num_devices; ++d) component_.push_back(d);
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
       {std::pair{&step.new_poses, "pose"}, std::pair{&step.new_landmarks, "landmark"},
        std::pair{&step.held, "held"}}) {
    const Status status = check(*keys, what);
    if (!status.ok()) return status;
  }
  for (const Edge& edge : step.edges) {
    if (!InRange(edge.from) || !InRange(edge.to)) {
      return Status::Error("edge " + std::to_string(edge.from) + " -> " +
                           std::to_string(edge.to) + " has a key outside [0, 2^40)");
    }
  }
  pending_.emplace_back(device, step);
  return Status::Ok();
}

void MapServer::Integrate(int device, const StepMessage& message) {
  DeviceState& state = devices_[device];
  const auto map_keys = [device](const std::vector<Key>& keys) {
    std::vector<Key> out;
    out.reserve(keys.size());
    for (const Key key : keys) out.push_back(MapKey(device, key));
    return out;
  };
  // The step in map keys; its fallback values moved from the device's frame into the
  // map's (the device's frame is where its first pose is the identity).
  const Eigen::VectorXd frame =
      state.first_pose >= 0 ? problem_.Value(state.first_pose) : IdentityPose(type_);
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
  const std::map<Key, Eigen::VectorXd> guesses = InitialGuesses(step, type_, problem_);
  const size_t known = state.arrival_order.size();
  for (const Key key : step.new_poses) {
    if (problem_.HasVariable(key)) continue;
    problem_.AddVariable(key, type_, guesses.at(key));
    if (state.first_pose < 0) {
      state.first_pose = key;
      problem_.SetConstant(key, true);  // the gauge of the device's own component
    }
    state.arrival_order.push_back(key);
  }
  for (const Key key : step.new_landmarks) {
    if (problem_.HasVariable(key)) continue;
    problem_.AddVariable(key, VariableType::kPoint3, guesses.at(key));
    state.arrival_order.push_back(key);
  }
  for (size_t i = known; i < state.arrival_order.size(); ++i) {
    state.arrival_step[state.arrival_order[i]] = message.step;
  }
  for (const Edge& edge : step.edges) {
    if (problem_.HasVariable(edge.from) && problem_.HasVariable(edge.to)) {
      edges_[problem_.AddEdge(edge)] = edge;
    }
  }
  const std::vector<Key> held = map_keys(message.held);
  state.held = std::set<Key>(held.begin(), held.end());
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
    ++cycle->inter_device_edges;
  }
  waiting_inter_device_ = std::move(still_waiting);
}

std::vector<std::pair<int, SummaryMessage>> MapServer::RunCycle(MapCycleSummary* cycle) {
  MapCycleSummary local;
  if (cycle == nullptr) cycle = &local;
  *cycle = MapCycleSummary();
  std::vector<std::pair<int, SummaryMessage>> summaries;
  if (pending_.empty()) return summaries;
  std::set<int> stepped;
  for (const auto& [device, step] : pending_) {
    Integrate(device, step);
    stepped.insert(device);
    ++cycle->steps_integrated;
  }
  pending_.clear();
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

  const auto summary_start = std::chrono::steady_clock::now();
  for (int d = 0; d < num_devices(); ++d) {
    if (devices_[d].first_pose < 0) continue;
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
  // The device's own variables only: its separators are its own.
  const std::vector<Key> separators_map = SelectSeparators(
      problem_, state.arrival_order, options_.policy, options_.separator_size);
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
    std::vector<Key> order = free_eliminate;
    order.insert(order.end(), keep.begin(), keep.end());
    const std::vector<FactorId> all_factors = problem_.FactorIds();  // ascending
    std::vector<FactorId> excluded;
    std::set_difference(all_factors.begin(), all_factors.end(), history_factors.begin(),
                        history_factors.end(), std::back_inserter(excluded));
    Eigen::SparseMatrix<double> hessian;
    Eigen::VectorXd gradient;
    status = solver_.System(problem_, order, excluded, &hessian, &gradient);
    if (status.ok()) {
      status = MarginalizeSystem(problem_, free_eliminate, keep, hessian, gradient, &marginal);
    }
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
      Sparsify(summary->marginal, *options_.sparsification, options_.summary_sparsification,
               &summary->sparse_priors);
  summary->marginal = LinearizedMarginal();
  if (!options_.sparse_linear_term) {
    for (LinearizedMarginal& piece : summary->sparse_priors) piece.gradient.setZero();
  }
  return sparsified;
}

}  // namespace csslam
