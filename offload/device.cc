#include "offload/device.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <tuple>

#include <Eigen/Cholesky>
#include <glog/logging.h>

#include "datasets/pose_ops.h"
#include "datasets/value_bounds.h"
#include "estimator/initial_values.h"
#include "estimator/marginal_prior_cost.h"
#include "estimator/marginalization.h"
#include "estimator/scoped_timer.h"
#include "estimator/sparsification.h"

namespace csslam {

bool DeviceOptions::IsValid(std::string* error) const {
  if (window_size < 1) {
    *error = "window_size must be >= 1";
    return false;
  }
  if (max_variables != 0 && max_variables < window_size) {
    *error = "max_variables must be 0 or >= window_size";
    return false;
  }
  if (iterations_per_step < 1) {
    *error = "iterations_per_step must be >= 1";
    return false;
  }
  if (!(prior_rank_threshold >= 0.0) || !(psd_tolerance >= 0.0)) {
    *error = "thresholds must be >= 0";
    return false;
  }
  if (!(summary_prior_floor >= 0.0) || !std::isfinite(summary_prior_floor)) {
    *error = "summary_prior_floor must be finite and >= 0";
    return false;
  }
  return true;
}

namespace {

FloorScope DefaultFloorScope(VariableType type, const DeviceOptions& options) {
  if (options.summary_prior_floor_scope.has_value()) return *options.summary_prior_floor_scope;
  return type == VariableType::kPose3 ? FloorScope::kAllDirections
                                      : FloorScope::kInformedDirections;
}

}  // namespace

DeviceSolverOptions DeviceSolverOptionsFor(VariableType type, const DeviceOptions& options) {
  DeviceSolverOptions solver;
  solver.relinearize_rotation_rad = options.relinearize_rotation_rad;
  if (DefaultFloorScope(type, options) == FloorScope::kAllDirections) {
    solver.condensed_prior_floor = options.summary_prior_floor;
  }
  // By the manifold, as measured (DeviceOptions says why).
  const bool pose2 = type == VariableType::kPose2;
  solver.relinearize_core_after_summary = options.relinearize_core_after_summary && pose2;
  solver.inline_relinearization = options.inline_relinearization.value_or(
      pose2 ? InlineRelinearization::kStopAndResolve : InlineRelinearization::kRecenter);
  return solver;
}

FloorScope Device::SummaryPriorFloorScope() const { return DefaultFloorScope(type_, options_); }

Device::Device(VariableType type, const DeviceOptions& options)
    : type_(type),
      options_(options),
      solver_(DeviceSolverOptionsFor(type, options)) {
  std::string error;
  CHECK(options_.IsValid(&error)) << error;
  if (options_.max_variables == 0) {
    options_.max_variables = options_.mode == DeviceOptions::Mode::kFixedLag
                                 ? options_.window_size
                                 : kDefaultMemoryBoundWindows * options_.window_size;
  }
  if (options_.max_local_prior_dimension < 0) {
    options_.max_local_prior_dimension =
        std::max(1, options_.window_size / 6) * TangentSize(type_);
  }
}

bool Device::TryAddEdge(const Edge& edge) {
  if (edges_.count(edge.id) > 0) return true;
  if (!problem_.HasVariable(edge.from) || !problem_.HasVariable(edge.to)) return false;
  const FactorId factor = problem_.AddEdge(edge);
  edges_[edge.id] = edge;
  edge_of_factor_[factor] = edge.id;
  return true;
}

void Device::RetryPendingEdges() {
  std::deque<Edge> still_pending;
  for (const Edge& edge : pending_edges_) {
    if (!TryAddEdge(edge)) still_pending.push_back(edge);
  }
  pending_edges_.swap(still_pending);
}

void Device::RestoreDroppedEdges(const std::set<Key>& separators) {
  // After the summary's drop the device holds its separators and what is newer than
  // the summary: an edge between them is not in the marginal (it has no historic end)
  // unless an end is a loop-closure variable that is not a separator (its package's
  // prior may count the edge).
  auto restorable = [&](Key key) {
    return problem_.HasVariable(key) &&
           (separators.count(key) > 0 || loop_closure_variables_.count(key) == 0);
  };
  std::deque<Edge> still_dropped;
  for (const Edge& edge : dropped_edges_) {
    if (edges_.count(edge.id) > 0) continue;  // held again (reloaded)
    if (restorable(edge.from) && restorable(edge.to) && TryAddEdge(edge)) continue;
    still_dropped.push_back(edge);
  }
  dropped_edges_.swap(still_dropped);
}

void Device::Retriangulate(Key key) {
  // Gauss-Newton on the point alone, every other variable of its factors held; the
  // point's tangent is its ambient vector, so the factors' Jacobians are used as
  // evaluated. Stops when the step is at rounding level of the point.
  constexpr int kMaxIterations = 10;
  const double tolerance = std::sqrt(std::numeric_limits<double>::epsilon());
  const std::vector<FactorId> factors = problem_.FactorsOf(key);
  if (factors.empty()) return;
  for (int iteration = 0; iteration < kMaxIterations; ++iteration) {
    Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
    Eigen::Vector3d g = Eigen::Vector3d::Zero();
    for (const FactorId id : factors) {
      const GraphProblem::FactorView factor = problem_.ViewFactor(id);
      const std::vector<Key>& keys = *factor.keys;
      std::vector<const double*> parameters;
      std::vector<double*> jacobians(keys.size(), nullptr);
      Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> jacobian(
          factor.cost->num_residuals(), 3);
      for (size_t i = 0; i < keys.size(); ++i) {
        parameters.push_back(problem_.MutableData(keys[i]));
        if (keys[i] == key) jacobians[i] = jacobian.data();
      }
      Eigen::VectorXd residual(factor.cost->num_residuals());
      if (!factor.cost->Evaluate(parameters.data(), residual.data(), jacobians.data())) {
        return;  // keep the value as moved
      }
      h += jacobian.transpose() * jacobian;
      g += jacobian.transpose() * residual;
    }
    const Eigen::LDLT<Eigen::Matrix3d> ldlt(h);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().minCoeff() > 0.0)) {
      return;  // not observable from what the device holds
    }
    const Eigen::Vector3d step = -ldlt.solve(g);
    if (!step.allFinite()) return;
    Eigen::Map<Eigen::Vector3d> point(problem_.MutableData(key));
    point += step;
    if (step.norm() <= tolerance * (1.0 + point.norm())) return;
  }
}

std::vector<std::int64_t> Device::HeldEdgeIds() const {
  std::vector<std::int64_t> ids;
  ids.reserve(edges_.size());
  for (const auto& [id, edge] : edges_) ids.push_back(id);
  std::sort(ids.begin(), ids.end());
  return ids;
}

void Device::RemoveVariable(Key key, std::deque<Edge>* dropped) {
  // Forget every factor that goes with the variable: edges, priors, packages.
  for (const FactorId id : problem_.FactorsOf(key)) {
    priors_.erase(std::remove(priors_.begin(), priors_.end(), id), priors_.end());
    loop_closure_priors_.erase(id);
    const auto edge = edge_of_factor_.find(id);
    if (edge != edge_of_factor_.end()) {
      if (dropped != nullptr) dropped->push_back(edges_.at(edge->second));
      edges_.erase(edge->second);
      edge_of_factor_.erase(edge);
    }
  }
  solver_.OnRemoveVariable(key);
  problem_.RemoveVariable(key);  // and its factors
  arrival_step_.erase(key);
  fixed_separators_.erase(key);
  loop_closure_variables_.erase(key);
}

void Device::ClearPriors() {
  for (const FactorId id : priors_) {
    if (problem_.HasFactor(id)) problem_.RemoveFactor(id);
  }
  priors_.clear();
}

void Device::UpdateGauge() {
  // The first pose ever seen is the gauge, as on the server.
  if (has_first_pose_ && problem_.HasVariable(first_pose_)) {
    problem_.SetConstant(first_pose_, true);
  }
}

StepMessage Device::AddStep(const Step& step) {
  const std::map<Key, Eigen::VectorXd> guesses = InitialGuesses(step, type_, problem_);
  for (const Key key : step.new_poses) {
    if (problem_.HasVariable(key)) continue;
    problem_.AddVariable(key, type_, guesses.at(key));
    arrival_step_[key] = step.index;
    if (!has_first_pose_) {
      has_first_pose_ = true;
      first_pose_ = key;
    }
  }
  for (const Key key : step.new_landmarks) {
    if (problem_.HasVariable(key)) continue;
    problem_.AddVariable(key, VariableType::kPoint3, guesses.at(key));
    arrival_step_[key] = step.index;
  }
  for (const Edge& edge : step.edges) {
    if (!TryAddEdge(edge)) {
      pending_edges_.push_back(edge);
      while (static_cast<int>(pending_edges_.size()) > options_.max_pending_edges) {
        pending_edges_.pop_front();
      }
    }
  }
  UpdateGauge();
  if (NumPoses() > options_.max_variables) MarginalizeOldest(step.index);

  StepMessage message;
  message.step = step.index;
  message.new_poses = step.new_poses;
  message.edges = step.edges;
  message.file_values = step.file_values;
  message.new_landmarks = step.new_landmarks;
  message.landmark_file_values = step.landmark_file_values;
  message.held = problem_.Keys();
  return message;
}

void Device::TrimDroppedEdges() {
  while (static_cast<int>(dropped_edges_.size()) > options_.max_pending_edges) {
    marginalized_at_.erase(dropped_edges_.front().from);
    marginalized_at_.erase(dropped_edges_.front().to);
    dropped_edges_.pop_front();
  }
}

// Fixed-lag behaviour: the oldest variables beyond the window are marginalized into
// a dense prior on their Markov blanket, so memory stays bounded without a server.
// The loop-closure packages' poses go first: the server counts on the device holding
// the last summary's separators and the poses newer than it (its next summary names
// them without a value), not the packages' historic poses, which it reloads when it
// needs them. Oldest by arrival otherwise.
void Device::MarginalizeOldest(int step) {
  std::vector<std::tuple<bool, int, Key>> by_age;  // (server counts on it, arrival, key)
  for (const auto& [key, arrival] : arrival_step_) {
    if (!IsPose(problem_.Type(key))) continue;
    by_age.emplace_back(loop_closure_variables_.count(key) == 0, arrival, key);
  }
  std::sort(by_age.begin(), by_age.end());
  const int target = options_.mode == DeviceOptions::Mode::kFixedLag
                         ? options_.max_variables
                         : std::max(options_.window_size, options_.max_variables * 9 / 10);
  const int excess = NumPoses() - target;
  std::vector<Key> oldest;
  std::set<Key> oldest_set;
  for (int i = 0; i < excess && i < static_cast<int>(by_age.size()); ++i) {
    oldest.push_back(std::get<2>(by_age[i]));
    oldest_set.insert(std::get<2>(by_age[i]));
  }
  // A landmark goes with the oldest poses when no remaining pose observes it.
  std::set<Key> orphans;
  for (const Key key : oldest) {
    for (const FactorId id : problem_.FactorsOf(key)) {
      if (edge_of_factor_.count(id) == 0) continue;
      for (const Key other : problem_.FactorKeys(id)) {
        if (problem_.Type(other) == VariableType::kPoint3) orphans.insert(other);
      }
    }
  }
  for (const Key landmark : orphans) {
    bool observed = false;
    for (const FactorId id : problem_.FactorsOf(landmark)) {
      if (edge_of_factor_.count(id) == 0) continue;
      for (const Key other : problem_.FactorKeys(id)) {
        if (other != landmark && oldest_set.count(other) == 0) observed = true;
      }
    }
    if (!observed) {
      oldest.push_back(landmark);
      oldest_set.insert(landmark);
    }
  }
  std::set<FactorId> factors;
  std::set<Key> blanket;
  for (const Key key : oldest) {
    for (const FactorId id : problem_.FactorsOf(key)) {
      factors.insert(id);
      for (const Key other : problem_.FactorKeys(id)) {
        if (oldest_set.count(other) == 0) blanket.insert(other);
      }
    }
  }
  LinearizedMarginal marginal;
  const Status status =
      MarginalizeDense(problem_, std::vector<FactorId>(factors.begin(), factors.end()),
                       oldest, std::vector<Key>(blanket.begin(), blanket.end()),
                       &marginal);
  for (const Key key : oldest) {
    marginalized_at_[key] = Marginalized{step, arrival_step_.at(key)};
    RemoveVariable(key, &dropped_edges_);
  }
  TrimDroppedEdges();
  if (!status.ok()) {
    LOG(WARNING) << "device: local marginalization dropped information: "
                 << status.message();
    return;
  }
  const int cap = options_.max_local_prior_dimension;
  if (cap > 0 && marginal.TangentDimension() > cap) {
    std::vector<LinearizedMarginal> pieces;
    const Status sparsified = Sparsify(marginal, SparsificationMethod::kChowLiuTree,
                                       SparsificationOptions(), &pieces);
    if (sparsified.ok()) {
      for (const LinearizedMarginal& piece : pieces) AddPrior(piece);
      return;
    }
    LOG(WARNING) << "device: local prior kept dense: " << sparsified.message();
  }
  AddPrior(marginal);
}

bool Device::AddPrior(const LinearizedMarginal& marginal, double relative_floor,
                      FloorScope scope) {
  if (marginal.empty()) return false;
  ceres::CostFunction* cost = MakeMarginalCost(marginal, options_.prior_rank_threshold,
                                               nullptr, relative_floor, scope);
  if (cost == nullptr) return false;  // no information
  priors_.push_back(problem_.AddFactor(cost, marginal.keys));
  return true;
}

std::int64_t Device::PriorFloats(FactorId id) const {
  // MarginalPriorCost: Λ (n x n), g (n) and the linearization point.
  const LinearizedMarginal& marginal = AsMarginalPrior(problem_.CostFunction(id))->marginal();
  const std::int64_t n = marginal.TangentDimension();
  return n * n + n + marginal.linearization_point.size();
}

int Device::NumPoses() const {
  int poses = 0;
  for (const auto& [key, step] : arrival_step_) poses += IsPose(problem_.Type(key)) ? 1 : 0;
  return poses;
}

bool Device::IsDeviceType(VariableType type) const {
  return type == type_ || (type_ == VariableType::kPose3 && type == VariableType::kPoint3);
}

// Messages carry values without types: in an SE(3) device a 3-vector is a landmark.
VariableType Device::TypeOfValue(const Eigen::VectorXd& value) const {
  if (type_ == VariableType::kPose3 && value.size() == AmbientSize(VariableType::kPoint3)) {
    return VariableType::kPoint3;
  }
  return type_;
}

SummaryOutcome Device::Reject(const Rejection& rejection) {
  ++summaries_rejected_;
  ++rejections_[RejectionReasonName(rejection.reason)];
  LOG(WARNING) << "device: summary rejected: " << rejection.message;
  return SummaryOutcome{false, rejection.reason, rejection.message};
}

SummaryOutcome Device::ApplySummary(const SummaryMessage& summary) {
  const ScopedTimer timer(&pending_apply_time_s_);
  return ApplySummaryUntimed(summary);
}

SummaryOutcome Device::ApplySummaryUntimed(const SummaryMessage& summary) {
  if (options_.mode == DeviceOptions::Mode::kFixedLag) {
    return Reject({RejectionReason::kUnexpected, "unexpected: a fixed-lag device takes no summaries"});
  }
  const Rejection problem = Validate(summary);
  if (!problem.ok()) return Reject(problem);

  const std::set<Key> separators(summary.separators.begin(), summary.separators.end());
  // Correction of the newest held separator: newer poses move rigidly with it so the
  // first iteration starts near the answer.
  Key newest_separator = 0;
  int newest_step = -1;
  for (const Key key : summary.separators) {
    auto it = arrival_step_.find(key);
    if (it != arrival_step_.end() && it->second >= newest_step &&
        IsPose(problem_.Type(key))) {
      newest_step = it->second;
      newest_separator = key;
    }
  }
  std::map<Key, Eigen::VectorXd> server_values;
  std::vector<Key> without_value;  // landmarks that keep the device's estimate
  for (size_t i = 0; i < summary.separators.size(); ++i) {
    if (summary.separator_values[i].size() == 0) {
      without_value.push_back(summary.separators[i]);
    } else {
      server_values[summary.separators[i]] = summary.separator_values[i];
    }
  }
  Eigen::VectorXd correction = IdentityPose(type_);
  if (newest_step >= 0) {
    correction = ComposePoses(type_, server_values.at(newest_separator),
                              InversePose(type_, problem_.Value(newest_separator)));
  }
  // Drop every variable not in S ∪ (poses newer than the summary).
  for (const Key key : problem_.Keys()) {
    if (separators.count(key) == 0 && arrival_step_.at(key) <= summary.server_step) {
      RemoveVariable(key, &dropped_edges_);
    }
  }
  ClearPriors();
  for (auto it = loop_closure_priors_.begin(); it != loop_closure_priors_.end();) {
    if (it->second <= summary.server_step) {
      problem_.RemoveFactor(it->first);
      it = loop_closure_priors_.erase(it);
    } else {
      ++it;
    }
  }
  for (const Key key : problem_.Keys()) {
    if (separators.count(key) == 0 && loop_closure_variables_.count(key) == 0) {
      problem_.SetValue(key, MoveRigidly(type_, problem_.Type(key), correction,
                                         problem_.Value(key)));
    }
  }
  // A landmark without a value moves with one of its observers that gets one...
  for (const Key key : without_value) {
    for (const FactorId id : problem_.FactorsOf(key)) {
      const auto edge = edge_of_factor_.find(id);
      if (edge == edge_of_factor_.end()) continue;
      const Key observer = edges_.at(edge->second).from;
      const auto value = server_values.find(observer);
      if (observer == key || value == server_values.end()) continue;
      const Eigen::VectorXd observer_correction =
          ComposePoses(type_, value->second, InversePose(type_, problem_.Value(observer)));
      problem_.SetValue(key, MoveRigidly(type_, VariableType::kPoint3, observer_correction,
                                         problem_.Value(key)));
      break;
    }
  }
  const std::set<Key> reloaded(summary.reloaded.begin(), summary.reloaded.end());
  for (const auto& [key, value] : server_values) {
    if (problem_.HasVariable(key)) {
      problem_.SetValue(key, value);
    } else {
      problem_.AddVariable(key, TypeOfValue(value), value);
      arrival_step_[key] = summary.server_step;
      if (reloaded.count(key) == 0) ++separators_taken_back_;
    }
  }
  // ... and is then re-triangulated from the observations the device holds, the poses
  // at their new values: with zero lag that is the server's estimate.
  for (const Key key : without_value) Retriangulate(key);
  for (const Edge& edge : summary.reloaded_edges) TryAddEdge(edge);
  RestoreDroppedEdges(separators);
  TrimDroppedEdges();
  for (auto it = marginalized_at_.begin(); it != marginalized_at_.end();) {
    it = it->second.at_step <= summary.server_step ? marginalized_at_.erase(it) : std::next(it);
  }
  RetryPendingEdges();

  for (const Key key : fixed_separators_) {
    if (problem_.HasVariable(key)) problem_.SetConstant(key, false);
  }
  fixed_separators_.clear();
  if (summary.kind == SummaryMessage::Kind::kBaseline) {
    for (const Key key : summary.separators) {
      problem_.SetConstant(key, true);
      fixed_separators_.insert(key);
    }
  } else {
    const bool condense =
        options_.condense_core &&
        summary.marginal.TangentDimension() >= options_.condense_min_dimension;
    // Each prior is rank-cut and floored once (MakeMarginalCost: that of a dense
    // summary prior, 470 dimensions on M3500, is most of a summary's application) and
    // held once, as its factor's marginal, which the core reads too.
    // The floor on the dense marginal only: a sparsified piece is on one or two poses,
    // without the boundary-wide weak directions the floor is for (bench/RESULTS.md,
    // "Right in 3D": floored pieces changed no error and cost 8% of the step's median).
    AddPrior(summary.marginal, options_.summary_prior_floor, SummaryPriorFloorScope());
    for (const LinearizedMarginal& piece : summary.sparse_priors) {
      AddPrior(piece, 0.0, FloorScope::kInformedDirections);
    }
    if (condense) {
      SetSolverCore(summary);
    } else {
      solver_.ClearCore();
    }
  }
  UpdateGauge();
  solver_.RelinearizeCoreAtLiveEstimate(&problem_, StepSolverOptions());  // the core just set, if any
  last_summary_step_ = summary.server_step;
  ++summaries_applied_;
  return SummaryOutcome{true, RejectionReason::kNone, ""};
}

SummaryOutcome Device::ApplyLoopClosure(const LoopClosurePackage& package) {
  if (options_.mode != DeviceOptions::Mode::kMarginal) {
    return Reject({RejectionReason::kUnexpected,
                   "unexpected: loop-closure package for a device without marginals"});
  }
  if (package.step <= last_summary_step_) {
    // Covered by a summary that overtook it: nothing wrong, nothing to do.
    return SummaryOutcome{false, RejectionReason::kCovered, "covered by the applied summary"};
  }
  if (package.variables.size() != package.values.size()) {
    return Reject({RejectionReason::kMalformed,
                   "malformed: loop-closure package variables and values differ"});
  }
  std::set<Key> variables(package.variables.begin(), package.variables.end());
  for (size_t i = 0; i < package.values.size(); ++i) {
    const Rejection bad = ValidateValue(package.variables[i], package.values[i]);
    if (!bad.ok()) {
      return Reject({bad.reason, bad.message + " (loop-closure variable " +
                                     std::to_string(package.variables[i]) + ")"});
    }
  }
  for (const Edge& edge : package.edges) {
    for (const Key key : {edge.from, edge.to}) {
      if (!problem_.HasVariable(key) && variables.count(key) == 0) {
        return Reject({RejectionReason::kMissingVariable,
                       "missing variable: loop-closure factor touches " + std::to_string(key)});
      }
    }
    const std::string bad = ValidateEdge(edge);
    if (!bad.empty()) {
      return Reject({RejectionReason::kMalformed, "malformed: loop-closure factor " + bad});
    }
  }
  Rejection problem = ValidateMarginal(package.prior, variables);
  if (!problem.ok()) return Reject({problem.reason, problem.message + " (loop-closure prior)"});
  for (size_t i = 0; i < package.sparse_priors.size(); ++i) {
    problem = ValidateMarginal(package.sparse_priors[i], variables);
    if (!problem.ok()) {
      return Reject({problem.reason, problem.message + " (loop-closure sparse prior " +
                                         std::to_string(i) + ")"});
    }
  }
  for (size_t i = 0; i < package.variables.size(); ++i) {
    const Key key = package.variables[i];
    if (problem_.HasVariable(key)) continue;  // held already: its estimate wins
    problem_.AddVariable(key, TypeOfValue(package.values[i]), package.values[i]);
    arrival_step_[key] = package.step;  // dropped with the summary that covers it
    loop_closure_variables_.insert(key);
  }
  // The prior only on variables the device did not hold: on held ones it would count
  // information the device already has (all or nothing, a sparsified prior's pieces as
  // the dense prior).
  std::vector<const LinearizedMarginal*> priors = {&package.prior};
  for (const LinearizedMarginal& piece : package.sparse_priors) priors.push_back(&piece);
  bool all_new = true;
  for (const LinearizedMarginal* prior : priors) {
    for (const Key key : prior->keys) {
      if (arrival_step_.at(key) != package.step) all_new = false;
    }
  }
  for (const LinearizedMarginal* prior : priors) {
    if (!all_new || prior->empty()) continue;
    ceres::CostFunction* cost = MakeMarginalCost(*prior, options_.prior_rank_threshold);
    if (cost != nullptr) {
      loop_closure_priors_[problem_.AddFactor(cost, prior->keys)] = package.step;
    }
  }
  for (const Edge& edge : package.edges) TryAddEdge(edge);
  RetryPendingEdges();
  UpdateGauge();
  ++packages_applied_;
  return SummaryOutcome{true, RejectionReason::kNone, ""};
}

StepAnswer Device::Solve(const Step& step) {
  const ceres::Solver::Options options = StepSolverOptions();
  StepAnswer answer;
  WindowSolverSummary summary;
  const int relinearizations = solver_.relinearizations();
  const double relinearization_s = solver_.relinearization_time_s();
  const double dense_factorization_s = solver_.dense_factorization_time_s();
  {
    const ScopedTimer timer(&answer.solve_time_s);
    solver_.Solve(&problem_, options, &summary, step.new_poses);
  }
  answer.core_relinearizations = solver_.relinearizations() - relinearizations;
  answer.relinearization_time_s = solver_.relinearization_time_s() - relinearization_s;
  answer.dense_factorization_time_s =
      solver_.dense_factorization_time_s() - dense_factorization_s;
  answer.kept_core_variables = solver_.kept_core_variables();
  answer.window = summary;
  answer.step = step.index;
  answer.summary_apply_time_s = pending_apply_time_s_;
  pending_apply_time_s_ = 0.0;
  for (const Key key : step.new_poses) {
    if (problem_.HasVariable(key)) answer.new_poses[key] = problem_.Value(key);
  }
  answer.variables = problem_.NumVariables();
  answer.factors = problem_.NumFactors();
  {
    const ScopedTimer timer(&answer.maintenance_time_s);
    solver_.RelinearizeAfterAnswer(&problem_);
  }
  return answer;
}

ceres::Solver::Options Device::StepSolverOptions() const {
  return SparseSolverOptions(options_.iterations_per_step, 1e-12, 1e-12, 1e-12);
}

// The core of the summary just applied: its separators, the edges among them and its
// priors (DeviceSolver).
void Device::SetSolverCore(const SummaryMessage& summary) {
  const std::set<Key> separators(summary.separators.begin(), summary.separators.end());
  std::vector<FactorId> edges;
  for (const auto& [factor, edge_id] : edge_of_factor_) {
    const Edge& edge = edges_.at(edge_id);
    if (separators.count(edge.from) > 0 && separators.count(edge.to) > 0) {
      edges.push_back(factor);
    }
  }
  std::vector<const LinearizedMarginal*> priors;
  for (const FactorId id : priors_) {
    priors.push_back(&AsMarginalPrior(problem_.CostFunction(id))->marginal());
  }
  solver_.SetCore(problem_, summary.separators, edges, priors_, priors);
}

std::int64_t Device::EstimatorBytes() const {
  std::int64_t doubles = 0;
  for (const Key key : problem_.Keys()) doubles += AmbientSize(problem_.Type(key));
  for (const auto& [id, held] : edges_) {
    doubles += held.measurement.size() + held.information.size();
  }
  // The priors held now (not every prior ever added: the local ones are consumed by the
  // next local marginalization, and summaries clear them).
  for (const FactorId id : priors_) doubles += PriorFloats(id);
  for (const auto& [id, step] : loop_closure_priors_) doubles += PriorFloats(id);
  // The condensed solve's frozen core model and its prior on the kept separators.
  return doubles * static_cast<std::int64_t>(sizeof(double)) + solver_.Bytes();
}

}  // namespace csslam
