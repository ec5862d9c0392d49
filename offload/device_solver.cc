#include "offload/device_solver.h"

#include <algorithm>
#include <cmath>

#include <glog/logging.h>

#include "estimator/eigenvalue_floor.h"
#include "estimator/scoped_timer.h"
#include "factors/pose_manifolds.h"

namespace csslam {

DeviceSolver::DeviceSolver(const DeviceSolverOptions& options)
    : options_(options),
      core_(CondensedCoreOptions{options.inline_relinearization ==
                                 InlineRelinearization::kRecenter}) {}

DeviceSolver::~DeviceSolver() = default;

void DeviceSolver::ClearCore() {
  core_.Clear();
  core_factors_.clear();
  kept_.clear();
  floored_kept_ = LinearizedMarginal();
  live_prior_floored_ = false;
}

void DeviceSolver::RefreshLivePrior() {
  if (options_.condensed_prior_floor <= 0.0) return;
  live_prior_floored_ =
      !core_.kept().empty() && FloorMarginalOnAllDirections(core_.kept(),
                                                            options_.condensed_prior_floor,
                                                            &floored_kept_);
  if (!live_prior_floored_) floored_kept_ = core_.kept();
}

void DeviceSolver::RecenterLivePrior() {
  if (options_.condensed_prior_floor <= 0.0) return;
  const LinearizedMarginal& kept = core_.kept();
  if (!live_prior_floored_ || floored_kept_.keys != kept.keys) {
    RefreshLivePrior();
    return;
  }
  // What FloorMarginalOnAllDirections returns for kept() now: Λ' depends on Λ alone,
  // which Recenter kept; g on the coordinates Λ informs (a diagonal entry above 1e-12
  // of the largest), zero elsewhere; the new point.
  const Eigen::VectorXd diagonal = kept.information.diagonal();
  const double largest = std::max(diagonal.maxCoeff(), 0.0);
  for (int i = 0; i < kept.TangentDimension(); ++i) {
    floored_kept_.gradient[i] = diagonal[i] > 1e-12 * largest ? kept.gradient[i] : 0.0;
  }
  floored_kept_.linearization_point = kept.linearization_point;
}

const LinearizedMarginal& DeviceSolver::live_prior() const {
  return options_.condensed_prior_floor > 0.0 ? floored_kept_ : core_.kept();
}

void DeviceSolver::OnRemoveVariable(Key key) {
  if (core_.Contains(key)) ClearCore();
}

void DeviceSolver::SetCore(const GraphProblem& problem, const std::vector<Key>& separators,
                           const std::vector<FactorId>& edge_factors,
                           const std::vector<FactorId>& prior_factors,
                           const std::vector<const LinearizedMarginal*>& priors) {
  ClearCore();
  const Status status = core_.Build(problem, separators, edge_factors, priors);
  if (!status.ok()) {
    LOG(WARNING) << "device: full solves until the next summary: " << status.message();
    ClearCore();
    return;
  }
  core_factors_.insert(edge_factors.begin(), edge_factors.end());
  core_factors_.insert(prior_factors.begin(), prior_factors.end());
  // T for the factors held now (the steps newer than the summary), so that the next
  // solves only add what their own factors reach; ordered last in the factor.
  std::set<Key> kept;
  for (const FactorId id : problem.FactorIds()) {
    if (core_factors_.count(id) > 0) continue;
    for (const Key key : problem.FactorKeys(id)) {
      if (core_.Contains(key)) kept.insert(key);
    }
  }
  // A model that is not positive definite is eliminated per growth instead.
  if (!core_.Factorize(std::vector<Key>(kept.begin(), kept.end())).ok()) return;
  if (!kept.empty() && !Condense(kept)) ClearCore();
}

void DeviceSolver::RelinearizeCoreAtLiveEstimate(GraphProblem* problem, const ceres::Solver::Options& options) {
  if (!options_.relinearize_core_after_summary || core_.empty()) return;
  WindowSolverSummary summary;
  Solve(problem, options, &summary);
  bool relinearized = false;
  CompleteRelinearization(problem, &relinearized);
}

bool DeviceSolver::Condense(const std::set<Key>& kept) {
  std::vector<Key> added;
  for (const Key key : kept) {
    if (kept_.count(key) == 0) added.push_back(key);
  }
  const Status status = core_.CondenseOnto(added);
  if (!status.ok()) {
    LOG(WARNING) << "device: full solves until the next summary: " << status.message();
    return false;
  }
  kept_ = kept;
  RefreshLivePrior();
  return true;
}

void DeviceSolver::SolveWhole(GraphProblem* problem, const ceres::Solver::Options& options,
                              WindowSolverSummary* summary) {
  // Windows with landmarks stay on Ceres: its ordering eliminates them first (Schur).
  if (problem->NumVariables(VariableType::kPoint3) > 0) {
    ceres::Solver::Summary ceres_summary;
    problem->Solve(options, &ceres_summary);
    *summary = WindowSolverSummary();
    summary->successful_iterations = ceres_summary.num_successful_steps;
    summary->iterations = ceres_summary.num_successful_steps + ceres_summary.num_unsuccessful_steps;
    summary->factorizations = ceres_summary.num_linear_solves;
    summary->initial_cost = ceres_summary.initial_cost;
    summary->final_cost = ceres_summary.final_cost;
    summary->converged = ceres_summary.termination_type == ceres::CONVERGENCE;
    summary->total_time_s = ceres_summary.total_time_in_seconds;
    return;
  }
  SolveDirect(problem, problem->FactorIds(), problem->Keys(), nullptr, options, summary);
}

void DeviceSolver::SolveDirect(GraphProblem* problem, const std::vector<FactorId>& factors,
                               const std::vector<Key>& variables,
                               const LinearizedMarginal* prior,
                               const ceres::Solver::Options& options,
                               WindowSolverSummary* summary,
                               const std::function<bool()>& stop_after_step) {
  WindowSolverOptions window_options;
  window_options.stop_after_step = stop_after_step;
  window_options.max_iterations = options.max_num_iterations;
  window_options.initial_trust_region_radius = options_.live_initial_radius;
  window_options.reuse_factorization_below = options_.live_reuse_factorization_below;
  const Status status = window_.Solve(problem, factors, variables, prior, window_options, summary);
  if (!status.ok()) LOG(WARNING) << "device: " << status.message();
  VLOG(1) << "device solve: " << variables.size() << " variables; " << summary->BriefReport()
          << "; ms: setup " << 1e3 * summary->setup_time_s << ", analysis "
          << 1e3 * summary->analysis_time_s << ", linearization "
          << 1e3 * summary->linearization_time_s << ", evaluation "
          << 1e3 * summary->evaluation_time_s << ", factorization "
          << 1e3 * summary->factorization_time_s << ", solves "
          << 1e3 * summary->linear_solve_time_s;
}

void DeviceSolver::Solve(GraphProblem* problem, const ceres::Solver::Options& options,
                         WindowSolverSummary* summary, const std::vector<Key>& answered) {
  if (core_.empty()) {
    SolveWhole(problem, options, summary);
    return;
  }
  std::vector<FactorId> live;
  std::set<Key> variables;  // of the live factors
  std::set<Key> kept = kept_;
  for (const FactorId id : problem->FactorIds()) {
    if (core_factors_.count(id) > 0) continue;
    live.push_back(id);
    for (const Key key : problem->FactorKeys(id)) {
      variables.insert(key);
      if (core_.Contains(key)) kept.insert(key);
    }
  }
  // No newer factor reaches the core while an answered variable lies in it (zero lag:
  // the summary covers the step): the core is the whole problem, solve it as such.
  const bool answered_in_core =
      std::any_of(answered.begin(), answered.end(),
                  [&](Key key) { return core_.Contains(key) && kept.count(key) == 0; });
  if (answered_in_core && kept.empty()) {
    SolveWhole(problem, options, summary);
    return;
  }
  if (kept.size() != kept_.size() && !Condense(kept)) {
    ClearCore();
    SolveWhole(problem, options, summary);
    return;
  }
  const double threshold = options_.inline_relinearize_rotation_rad;
  const bool recenter = options_.inline_relinearization == InlineRelinearization::kRecenter;
  std::function<bool()> after_step;
  if (threshold > 0.0 && recenter) {
    // Once a kept variable has rotated past the threshold the core is recentered and
    // the solve goes on with the new linear term (the curvature, so the factor, is the
    // same). A failure has cleared the core: stop.
    after_step = [&] {
      return KeptRotation(*problem) > threshold && !RelinearizeCore(problem, true);
    };
  } else if (threshold > 0.0 &&
             options_.inline_relinearization == InlineRelinearization::kStopAndResolve) {
    // ... or relinearized and the step solved again: the first solve ends there
    // instead of converging on the old linearization.
    after_step = [&] { return KeptRotation(*problem) > threshold; };
  }
  SolveLive(problem, live, variables, options, summary, after_step);
  if (core_.empty()) {
    SolveWhole(problem, options, summary);
    return;
  }
  if (threshold <= 0.0) return;
  bool relinearized = false;
  if (!RelinearizeIfNeeded(problem, threshold, recenter, &relinearized)) {
    SolveWhole(problem, options, summary);
    return;
  }
  if (relinearized) SolveLive(problem, live, variables, options, summary);
}

bool DeviceSolver::RelinearizeAfterAnswer(GraphProblem* problem) {
  bool relinearized = false;
  CompleteRelinearization(problem, &relinearized);
  return relinearized;
}

bool DeviceSolver::CompleteRelinearization(GraphProblem* problem, bool* relinearized) {
  if (core_.empty() || !core_.recentered()) {
    return RelinearizeIfNeeded(problem, options_.relinearize_rotation_rad, false, relinearized);
  }
  *relinearized = true;  // its curvature is from an older point, however far
  return RelinearizeCore(problem, false);
}

bool DeviceSolver::RelinearizeIfNeeded(GraphProblem* problem, double threshold,
                                       bool recenter, bool* relinearized) {
  *relinearized = false;
  if (core_.empty() || threshold <= 0.0 || KeptRotation(*problem) <= threshold) {
    return true;
  }
  *relinearized = true;
  return RelinearizeCore(problem, recenter);
}

bool DeviceSolver::RelinearizeCore(GraphProblem* problem, bool recenter) {
  ++relinearizations_;
  const ScopedTimer timer(&relinearization_time_s_);
  const bool recentering = recenter && core_.factorized();
  Status status = recentering ? core_.Recenter(problem) : core_.Relinearize(problem);
  if (status.ok() && !core_.factorized()) {
    // Eliminated model: condense again onto the same T.
    const std::set<Key> kept = kept_;
    kept_.clear();
    if (!Condense(kept)) status = Status::Error("condensation after relinearizing failed");
  }
  if (!status.ok()) {
    LOG(WARNING) << "device: full solves until the next summary: " << status.message();
    ClearCore();
    return false;
  }
  if (recentering) {
    RecenterLivePrior();
  } else {
    RefreshLivePrior();
  }
  return true;
}

double DeviceSolver::KeptRotation(const GraphProblem& problem) const {
  double largest = 0.0;
  for (size_t i = 0, a = 0; i < core_.kept().keys.size(); ++i) {
    const VariableType type = core_.kept().types[i];
    Eigen::VectorXd delta(TangentSize(type));
    MinusWithJacobian(type, problem.Value(core_.kept().keys[i]).data(),
                      core_.kept().linearization_point.data() + a, delta.data(), nullptr);
    a += AmbientSize(type);
    if (type == VariableType::kPose2) largest = std::max(largest, std::abs(delta[2]));
    if (type == VariableType::kPose3) largest = std::max(largest, delta.tail<3>().norm());
  }
  return largest;
}

void DeviceSolver::SolveLive(GraphProblem* problem, const std::vector<FactorId>& live,
                             std::set<Key> variables, const ceres::Solver::Options& options,
                             WindowSolverSummary* summary,
                             const std::function<bool()>& stop_after_step) {
  variables.insert(kept_.begin(), kept_.end());
  SolveDirect(problem, live, std::vector<Key>(variables.begin(), variables.end()),
              &live_prior(), options, summary, stop_after_step);
}

std::int64_t DeviceSolver::Bytes() const { return core_.empty() ? 0 : core_.Bytes(); }

}  // namespace csslam
