#include "offload/server.h"

#include <algorithm>
#include <cmath>
#include <chrono>
#include <iterator>
#include <limits>

#include <glog/logging.h>

#include "estimator/initial_values.h"
#include "estimator/marginalization.h"
#include "estimator/sparsification.h"

namespace csslam {

bool ServerOptions::IsValid(std::string* error) const {
  if (separator_size < 1) {
    *error = "separator_size must be >= 1";
    return false;
  }
  if (max_iterations < 0) {
    *error = "max_iterations must be >= 0";
    return false;
  }
  if (!(function_tolerance >= 0.0)) {
    *error = "function_tolerance must be >= 0";
    return false;
  }
  if (!(initial_trust_region_radius > 0.0) || !std::isfinite(initial_trust_region_radius)) {
    *error = "initial_trust_region_radius must be finite and > 0";
    return false;
  }
  if (summary_sparsification &&
      (!(summary_sparsification->relative_regularization >= 0.0) ||
       !std::isfinite(summary_sparsification->relative_regularization))) {
    *error = "summary_sparsification.relative_regularization must be finite and >= 0";
    return false;
  }
  return true;
}

SparsificationOptions SummarySparsification(const ServerOptions& options, VariableType type) {
  if (options.summary_sparsification) return *options.summary_sparsification;
  return SparsificationOptions{type == VariableType::kPose3 ? 1e-4 : 1e-5};
}

namespace {

KeptSystemSolverOptions SolverOptions(const ServerOptions& options) {
  KeptSystemSolverOptions solver;
  solver.max_iterations = options.max_iterations;
  solver.function_tolerance = options.function_tolerance;
  solver.initial_trust_region_radius = options.initial_trust_region_radius;
  return solver;
}

}  // namespace

Server::Server(VariableType type, const ServerOptions& options)
    : type_(type), options_(options), solver_(SolverOptions(options)) {
  std::string error;
  CHECK(options_.IsValid(&error)) << error;
}

void Server::Receive(const StepMessage& step) {
  std::lock_guard<std::mutex> lock(pending_mutex_);
  pending_.push_back(step);
}

std::optional<LoopClosurePackage> Server::OnStep(const StepMessage& step) {
  Receive(step);
  return LoopClosurePackageFor(step);
}

std::optional<LoopClosurePackage> Server::LoopClosurePackageFor(const StepMessage& step) {
  if (!options_.early_loop_closure) return std::nullopt;
  SyncFrontEnd();
  if (step.step <= front_synced_step_) {
    ++covered_packages_skipped_;
    return std::nullopt;
  }
  return MakeLoopClosurePackage(step);
}

void Server::SyncFrontEnd() {
  std::vector<StepMessage> steps;
  std::vector<std::pair<Key, Eigen::VectorXd>> values;
  {
    std::lock_guard<std::mutex> lock(published_mutex_);
    steps.swap(published_steps_);
    values.swap(published_values_);
  }
  for (const StepMessage& step : steps) {
    AddToGraph(step, &front_problem_, &front_arrival_order_, nullptr);
    front_synced_step_ = std::max(front_synced_step_, step.step);
  }
  for (const auto& [key, value] : values) front_problem_.SetValue(key, value);
}

void Server::Publish() {
  if (!options_.early_loop_closure) return;
  std::vector<std::pair<Key, Eigen::VectorXd>> values;
  values.reserve(problem_.NumVariables());
  for (const Key key : problem_.Keys()) values.emplace_back(key, problem_.Value(key));
  std::lock_guard<std::mutex> lock(published_mutex_);
  for (StepMessage& step : integrated_) published_steps_.push_back(std::move(step));
  integrated_.clear();
  published_values_ = std::move(values);  // the latest estimate replaces older ones
}

Server::History Server::HistoryOutside(const GraphProblem& problem,
                                       const std::vector<Key>& arrival_order,
                                       const std::set<Key>& on_device) {
  // Sorted vectors rather than sets: this visits the whole history every cycle.
  History history;
  for (const Key key : arrival_order) {
    if (on_device.count(key) > 0) continue;
    history.variables.push_back(key);
    const std::vector<FactorId> of = problem.FactorsOf(key);
    history.factors.insert(history.factors.end(), of.begin(), of.end());
  }
  std::sort(history.factors.begin(), history.factors.end());
  history.factors.erase(std::unique(history.factors.begin(), history.factors.end()),
                        history.factors.end());
  for (const FactorId id : history.factors) {
    const std::vector<Key>& keys = problem.FactorKeys(id);
    history.touched.insert(history.touched.end(), keys.begin(), keys.end());
  }
  std::sort(history.touched.begin(), history.touched.end());
  history.touched.erase(std::unique(history.touched.begin(), history.touched.end()),
                        history.touched.end());
  return history;
}

std::optional<LoopClosurePackage> Server::MakeLoopClosurePackage(const StepMessage& step) {
  // The front end's copy, never the back end's problem (which a cycle may be solving).
  const GraphProblem& graph = front_problem_;
  const std::set<Key> held(step.held.begin(), step.held.end());
  std::set<Key> lc_variables;
  LoopClosurePackage package;
  package.step = step.step;
  for (const Edge& edge : step.edges) {
    bool touches_history = false;
    for (const Key key : {edge.from, edge.to}) {
      if (held.count(key) == 0 && graph.HasVariable(key)) {
        lc_variables.insert(key);
        touches_history = true;
      }
    }
    if (touches_history) package.edges.push_back(edge);
  }
  if (package.edges.empty()) return std::nullopt;
  // P(Θlc | Zh): the historic factors' Gaussian marginalized onto Θlc alone.
  const History history = HistoryOutside(graph, front_arrival_order_, held);
  std::vector<Key> eliminate;
  for (const Key key : history.touched) {
    if (lc_variables.count(key) == 0) eliminate.push_back(key);
  }
  const Status status = MarginalizeThroughCovariance(
      graph, history.factors, eliminate,
      std::vector<Key>(lc_variables.begin(), lc_variables.end()), &package.prior);
  if (!status.ok()) {
    LOG(WARNING) << "server: no loop-closure package for step " << step.step << ": "
                 << status.message();
    return std::nullopt;
  }
  // Centred at the server's estimate: given the separators at theirs, that is where the
  // history puts Θlc (the server's optimum has zero gradient on every historic
  // variable); the marginal's own mean would pull Θlc to the history-only optimum.
  if (!options_.loop_closure_prior_linear_term) package.prior.gradient.setZero();
  for (const Key key : package.prior.keys) {
    package.variables.push_back(key);
    package.values.push_back(graph.Value(key));
  }
  // +s, when Θlc holds landmarks: sparsified as the summaries are (on a revisit Θlc
  // holds tens of landmarks, and their dense prior was most of what the packages sent).
  // A pose-only package (a few poses) keeps its dense prior.
  const bool landmarks =
      std::any_of(package.prior.types.begin(), package.prior.types.end(),
                  [](VariableType type) { return type == VariableType::kPoint3; });
  if (options_.sparsification && landmarks) {
    const Status sparsified =
        Sparsify(package.prior, *options_.sparsification,
                 SummarySparsification(options_, type_), &package.sparse_priors);
    if (sparsified.ok()) {
      package.prior = LinearizedMarginal();
    } else {
      package.sparse_priors.clear();  // the dense prior, then
    }
  }
  // A constant Θlc (the gauge) has no tangent block in the prior: send its value.
  for (const Key key : lc_variables) {
    if (graph.IsConstant(key)) {
      package.variables.push_back(key);
      package.values.push_back(graph.Value(key));
    }
  }
  return package;
}

void Server::AddToGraph(const StepMessage& message, GraphProblem* problem,
                        std::vector<Key>* arrival_order,
                        std::vector<std::pair<FactorId, Edge>>* factors) const {
  Step step;
  step.index = message.step;
  step.new_poses = message.new_poses;
  step.edges = message.edges;
  step.file_values = message.file_values;
  step.new_landmarks = message.new_landmarks;
  step.landmark_file_values = message.landmark_file_values;
  const std::map<Key, Eigen::VectorXd> guesses = InitialGuesses(step, type_, *problem);
  for (const Key key : message.new_poses) {
    if (problem->HasVariable(key)) continue;
    const bool first = problem->NumVariables() == 0;
    problem->AddVariable(key, type_, guesses.at(key));
    if (first) problem->SetConstant(key, true);  // gauge
    arrival_order->push_back(key);
  }
  for (const Key key : message.new_landmarks) {
    if (problem->HasVariable(key)) continue;
    problem->AddVariable(key, VariableType::kPoint3, guesses.at(key));
    arrival_order->push_back(key);
  }
  for (const Edge& edge : message.edges) {
    if (problem->HasVariable(edge.from) && problem->HasVariable(edge.to)) {
      const FactorId id = problem->AddEdge(edge);
      if (factors != nullptr) factors->emplace_back(id, edge);
    }
  }
}

void Server::Integrate(const StepMessage& message) {
  const size_t known = arrival_order_.size();
  std::vector<std::pair<FactorId, Edge>> factors;
  AddToGraph(message, &problem_, &arrival_order_, &factors);
  for (size_t i = known; i < arrival_order_.size(); ++i) {
    arrival_step_[arrival_order_[i]] = message.step;
  }
  for (auto& [id, edge] : factors) edges_[id] = std::move(edge);
  if (options_.early_loop_closure) integrated_.push_back(message);
  device_held_ = std::set<Key>(message.held.begin(), message.held.end());
  last_step_ = std::max(last_step_, message.step);
}

std::optional<SummaryMessage> Server::RunCycle(ServerCycleSummary* cycle, bool publish,
                                               bool summarize) {
  ServerCycleSummary local;
  if (cycle == nullptr) cycle = &local;
  *cycle = ServerCycleSummary();
  std::deque<StepMessage> steps;
  int resume_step = -1;
  std::optional<KnownSummary> known;
  int generation = 0;
  {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    steps.swap(pending_);
    resume_step = resume_step_;
    known.swap(resume_known_);
    generation = resume_generation_;
  }
  // DeviceResumed with a known summary: the record continues from it.
  if (known.has_value()) {
    last_summary_in_flight_ = known->server_step >= 0;
    if (last_summary_in_flight_) {
      last_summary_step_ = known->server_step;
      last_separators_ = std::set<Key>(known->separators.begin(), known->separators.end());
    }
    no_summary_through_ = known->server_step;
  }
  if (steps.empty()) return std::nullopt;
  for (const StepMessage& step : steps) {
    Integrate(step);
    ++cycle->steps_integrated;
  }
  // After DeviceResumed: no summary before the held list of `resume_step` is in; once
  // it is (device_held_ now), the record restarts from it alone.
  bool resumed_record = true;
  if (resume_step >= 0) {
    if (last_step_ < resume_step) {
      resumed_record = false;
    } else {
      last_summary_in_flight_ = false;
      std::lock_guard<std::mutex> lock(pending_mutex_);
      if (resume_step_ == resume_step) resume_step_ = -1;  // unless another resume came
    }
  }
  // A summary sent earlier may have made the device drop variables after it
  // reported them: model its drop rule, so that reloads err on the side of more.
  if (last_summary_in_flight_) {
    for (auto it = device_held_.begin(); it != device_held_.end();) {
      const bool kept = last_separators_.count(*it) > 0 || ArrivedAfterLastSummary(*it);
      it = kept ? std::next(it) : device_held_.erase(it);
    }
    // ... and holds that summary's separators, reloaded ones included.
    device_held_.insert(last_separators_.begin(), last_separators_.end());
  }
  const auto solve_start = std::chrono::steady_clock::now();
  const KeptSystemSolverSummary solver_summary = solver_.Solve(&problem_);
  cycle->iterations = solver_summary.iterations;
  cycle->final_cost = solver_summary.final_cost;
  cycle->factor_time_s = solver_summary.factor_time_s;
  cycle->linearize_time_s = solver_summary.linearize_time_s;
  cycle->layout_time_s = solver_summary.layout_time_s;
  cycle->analysis_time_s = solver_summary.analysis_time_s;
  cycle->factorizations = solver_summary.factorizations;
  cycle->reused_factors = solver_summary.reused_factors;
  cycle->system_bytes = solver_.Bytes();
  cycle->solve_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - solve_start).count();
  cycle->server_step = last_step_;
  if (publish) Publish();
  if (!summarize || !resumed_record || last_step_ <= no_summary_through_) return std::nullopt;

  SummaryMessage summary;
  const auto summary_start = std::chrono::steady_clock::now();
  const Status status = Summarize(&summary, cycle);
  VLOG(1) << "server cycle at step " << last_step_ << ": " << cycle->steps_integrated
          << " steps, " << cycle->iterations << " iterations (cost "
          << solver_summary.initial_cost << " -> " << cycle->final_cost << "), solve "
          << cycle->solve_time_s << " s, summary "
          << std::chrono::duration<double>(std::chrono::steady_clock::now() - summary_start)
                 .count()
          << " s; " << summary.separators.size() << " separators ("
          << cycle->separator_landmarks << " landmarks, " << cycle->landmark_values
          << " with values), boundary " << cycle->boundary_size
          << ", " << summary.CountFloats() << " floats";
  if (!status.ok()) {
    cycle->error = status.message();
    LOG(WARNING) << "server: no summary this cycle: " << status.message();
    return std::nullopt;
  }
  {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    // Built on the record a resume during the cycle replaced: the next cycle's instead.
    if (resume_generation_ != generation) return std::nullopt;
  }
  last_summary_step_ = summary.server_step;
  last_summary_in_flight_ = true;
  last_separators_ = std::set<Key>(summary.separators.begin(), summary.separators.end());
  for (const Key key : summary.separators) device_held_.insert(key);
  return summary;
}

bool Server::DeviceResumed(int next_step, std::optional<KnownSummary> known) {
  if (!RecordDecidesSummaries()) {
    return false;  // temporal SE(2): the summaries depend on no record (server.h)
  }
  std::lock_guard<std::mutex> lock(pending_mutex_);
  ++resume_generation_;
  if (known.has_value()) {
    resume_step_ = -1;
    resume_known_ = std::move(known);
    return true;
  }
  resume_known_.reset();
  // A Hello's next step is any int32 >= 0: saturate rather than overflow.
  resume_step_ = next_step < std::numeric_limits<int>::max() ? std::max(0, next_step) + 1
                                                             : next_step;
  return true;
}

bool Server::ArrivedAfterLastSummary(Key key) const {
  const auto step = arrival_step_.find(key);
  return step != arrival_step_.end() && step->second > last_summary_step_;
}

Status Server::Summarize(SummaryMessage* summary, ServerCycleSummary* cycle) {
  summary->kind = options_.summary_kind;
  summary->server_step = last_step_;
  // Spatial: also the poses that arrived since the previous summary (at most W).
  const int recent = PosesSinceLastSummary(problem_, arrival_order_, arrival_step_,
                                           last_summary_step_, options_.policy,
                                           options_.separator_size);
  summary->separators = SelectSeparators(problem_, arrival_order_, options_.policy,
                                         options_.separator_size, recent);
  const std::set<Key> separators(summary->separators.begin(), summary->separators.end());
  for (const Key key : summary->separators) {
    summary->separator_values.push_back(problem_.Value(key));
    if (problem_.Type(key) == VariableType::kPoint3) ++cycle->separator_landmarks;
  }
  cycle->landmark_values = cycle->separator_landmarks;
  // Reloads: separators the device does not hold, with the factors among the
  // separators that touch them.
  std::set<FactorId> reload_factors;
  for (const Key key : summary->separators) {
    if (device_held_.count(key) > 0) continue;
    summary->reloaded.push_back(key);
    for (const FactorId id : problem_.FactorsOf(key)) {
      const std::vector<Key>& keys = problem_.FactorKeys(id);
      if (separators.count(keys[0]) && separators.count(keys[1])) reload_factors.insert(id);
    }
  }
  for (const FactorId id : reload_factors) summary->reloaded_edges.push_back(edges_.at(id));
  if (summary->kind == SummaryMessage::Kind::kBaseline) return Status::Ok();

  // The marginal of the historic variables onto the boundary B: the separators that
  // share a factor with the history, from the historic factors Zh alone.
  const History history = HistoryOutside(problem_, arrival_order_, separators);
  std::vector<Key> boundary;
  for (const Key key : history.touched) {
    if (separators.count(key) > 0) boundary.push_back(key);
  }
  cycle->boundary_size = static_cast<int>(boundary.size());
  OmitInteriorLandmarkValues(boundary, summary, cycle);
  if (history.variables.empty()) return Status::Ok();
  // From the system the cycle's solve has just linearized: all factors but those among
  // the separators alone (the ones outside Zh), over the free historic variables then
  // the boundary.
  std::vector<Key> eliminate;
  std::vector<Key> keep;
  for (const Key key : history.variables) {
    if (!problem_.IsConstant(key)) eliminate.push_back(key);
  }
  for (const Key key : boundary) {
    if (!problem_.IsConstant(key)) keep.push_back(key);
  }
  const std::vector<FactorId> all_factors = problem_.FactorIds();  // ascending
  std::vector<FactorId> excluded;
  std::set_difference(all_factors.begin(), all_factors.end(), history.factors.begin(),
                      history.factors.end(), std::back_inserter(excluded));
  const auto marginal_start = std::chrono::steady_clock::now();
  Status status = solver_.Marginal(problem_, eliminate, keep, excluded, &summary->marginal);
  cycle->marginal_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - marginal_start).count();
  if (!status.ok()) return status;
  if (!options_.include_linear_term) summary->marginal.gradient.setZero();
  if (!options_.sparsification) return status;
  const SparsificationMethod method = *options_.sparsification;
  const Status sparsified = Sparsify(summary->marginal, method,
                                     SummarySparsification(options_, type_),
                                     &summary->sparse_priors);
  summary->marginal = LinearizedMarginal();
  if (!options_.sparse_linear_term) {
    for (LinearizedMarginal& piece : summary->sparse_priors) piece.gradient.setZero();
  }
  return sparsified;
}

void Server::OmitInteriorLandmarkValues(const std::vector<Key>& boundary,
                                        SummaryMessage* summary,
                                        ServerCycleSummary* cycle) const {
  const std::set<Key> in_boundary(boundary.begin(), boundary.end());
  for (size_t i = 0; i < summary->separators.size(); ++i) {
    const Key key = summary->separators[i];
    if (problem_.Type(key) != VariableType::kPoint3 || in_boundary.count(key) > 0 ||
        device_held_.count(key) == 0) {
      continue;
    }
    summary->separator_values[i] = Eigen::VectorXd();
    --cycle->landmark_values;
  }
}

}  // namespace csslam
