#ifndef CSSLAM_OFFLOAD_SERVER_H_
#define CSSLAM_OFFLOAD_SERVER_H_

#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "base/status.h"
#include "estimator/graph_problem.h"
#include "estimator/kept_system_solver.h"
#include "estimator/sparsification.h"
#include "offload/messages.h"
#include "offload/separators.h"

namespace csslam {

struct ServerOptions {
  SeparatorPolicy policy = SeparatorPolicy::kTemporal;
  SummaryMessage::Kind summary_kind = SummaryMessage::Kind::kMarginal;
  // Sparsify the marginal (+s) by this method; none: send it dense.
  std::optional<SparsificationMethod> sparsification;
  // The summaries' sparsification ε (relative to max diag Λ). Unset: by the manifold
  // (SummarySparsification): 1e-5 on SE(2), 1e-4 on SE(3). Not the 1e-9 of a bare
  // regularization: a piece keeps its full slope g_i (the history's pull on that
  // separator, balanced in Λ only through the correlations a piece drops) and gets about
  // ε·max(diag Λ) of curvature along Λ's weak directions, so its own minimum lies
  // g_i/(ε·max diag) away. Too small an ε leaves the device's window at a balance of
  // such pulls, and its solves spend their whole iteration budget on rejected steps:
  // M3500 spatial+s+lc at 1e-9 (kilometres away), parking-garage W = 300 spatial+s+lc at
  // 1e-5 (tens of metres; a rigid rotation of a 3D window moves its far poses by metres,
  // and four solves in a row end 7-18 m off). bench/RESULTS.md, "Sparsification floor"
  // and "Right in 3D, third round".
  std::optional<SparsificationOptions> summary_sparsification;
  bool early_loop_closure = false;  ///< +lc: front-end loop-closure packages
  // Keep the linear term of P(Θlc | Zh) (its mean) instead of centring it at the
  // server's estimate of Θlc.
  bool loop_closure_prior_linear_term = false;
  int separator_size = 300;    ///< W
  int max_iterations = 20;     ///< Levenberg-Marquardt iterations per cycle
  double function_tolerance = 1e-10;
  // Each cycle starts from the last one's optimum plus a few steps' new poses, where
  // Gauss-Newton converges in 2-4 steps. Ceres' default (1e4) damps by diag(H)/1e4
  // and grows 3x per step, so the cycle crept along M3500's flat directions for 11
  // iterations on average (20 at loop closures, cycles up to 0.5 s, summaries late by
  // 25 steps). Rejected steps still shrink the radius (bench/RESULTS.md, "Server
  // trust region").
  double initial_trust_region_radius = 1e12;
  // Ablation only: drop the marginal's linear term g (a prior centred at x̄ then
  // counts the separator and new factors' pull twice; docs/concepts.md, "Summaries").
  bool include_linear_term = true;
  // Ablation: sparsified pieces without linear terms (centred at x̄) rather than
  // with the marginal's gradient.
  bool sparse_linear_term = true;

  bool IsValid(std::string* error) const;
};

// ServerOptions::summary_sparsification, or the manifold's default.
SparsificationOptions SummarySparsification(const ServerOptions& options, VariableType type);

struct ServerCycleSummary {
  int steps_integrated = 0;
  int server_step = -1;
  int iterations = 0;
  double solve_time_s = 0.0;  ///< wall time of the cycle's solve (the rest: the summary)
  double factor_time_s = 0.0;  ///< ... of which CHOLMOD's factorizations and solves
  double linearize_time_s = 0.0;  ///< ... of which residuals, Jacobians and H
  double layout_time_s = 0.0;     ///< ... of which the kept layout's rebuild
  double analysis_time_s = 0.0;   ///< ... of which (in factor_time_s) symbolic analyses
  int factorizations = 0;         ///< the solve's numeric factorizations
  int reused_factors = 0;         ///< ... and its steps with the factor before reused
  double marginal_time_s = 0.0;   ///< wall time of the summary's marginal (its factorization)
  std::int64_t system_bytes = 0;  ///< the kept linear system's memory (KeptSystemSolver)
  double final_cost = 0.0;
  int boundary_size = 0;
  int separator_landmarks = 0;  ///< landmarks among the summary's separators
  int landmark_values = 0;      ///< ... of which the summary carries the value
  std::string error;  ///< why no summary was produced, if so
};

// The server role: the full-history problem, grown in place and re-solved
// warm-started each back-end cycle, and the summaries for one device.
//
// Threads: the front end (Receive, LoopClosurePackageFor, OnStep, HasPendingSteps) may
// be called on one thread while the back end (RunCycle) runs on another; none waits
// for a cycle. Receive only queues the step (a short lock; any thread), and the front
// end builds loop-closure packages from its
// own copy of the graph, which it brings up to date from what the back end publishes
// at the end of each cycle (the steps it integrated and its estimate). A package is
// thus built from the estimate of the last finished cycle, as when the two are called
// in turn. problem() and last_step() belong to the back end's thread.
class Server {
 public:
  Server(VariableType type, const ServerOptions& options);

  // Caches a step until the next cycle (a short lock: callable from any thread).
  void Receive(const StepMessage& step);
  // The front end, with early loop closure: the package of the step's factors that
  // touch variables the device does not hold, built from the last finished cycle's
  // graph (none when there are no such factors, when their prior cannot be formed, or
  // when a finished cycle has already integrated the step: its summary, sent at that
  // cycle's end, reaches the device first and covers the package).
  std::optional<LoopClosurePackage> LoopClosurePackageFor(const StepMessage& step);
  // Receive, then (with early loop closure) LoopClosurePackageFor.
  std::optional<LoopClosurePackage> OnStep(const StepMessage& step);
  // Packages LoopClosurePackageFor did not build because a cycle had covered their step.
  int covered_packages_skipped() const { return covered_packages_skipped_; }
  bool HasPendingSteps() const {
    std::lock_guard<std::mutex> lock(pending_mutex_);
    return !pending_.empty();
  }
  // One back-end cycle: integrate the cached steps, solve, summarize. Returns no
  // summary when nothing was integrated, the marginal failed (see `cycle`), or the
  // device has resumed and the step DeviceResumed waits for is not integrated yet.
  // `publish`: hand the cycle's estimate and steps to the front end as soon as the
  // solve ends (the threaded runtimes); false leaves that to Publish() (the simulation,
  // which publishes at the cycle's simulated end). `summarize` false: integrate and
  // solve only, no summary (a replay's catch-up, whose summaries the device has moved
  // past: the marginal was half of a catch-up's time); the drop rule the server models
  // for the device then still follows the last summary it did produce.
  std::optional<SummaryMessage> RunCycle(ServerCycleSummary* cycle = nullptr,
                                         bool publish = true, bool summarize = true);
  // Back end: publishes the last cycle's integrated steps and estimate to the front end.
  void Publish();

  // The device has resumed: a Hello on a new stream (after a reconnect, a failover to
  // this server, this server's restart) saying that it will produce step `next_step`
  // next. Callable from any thread, also during a cycle.
  //
  // The contract that rebuilds the server's record of what the device holds (which
  // separators a summary must reload) from what the device tells it, instead of
  // carrying it in the session's log: the held list of step s is the device's
  // variables after it added step s, before it applied the summaries that had reached
  // it (offload/device_step.h), and the device applies the summaries it gets in order.
  // A resumed device may have applied summaries this Server never made (another
  // server's, before a failover; this process's before a restart) or missed some it
  // did (lost with the old stream), and the old stream's messages all reach the
  // device before its Hello: its step `next_step` applies every one of them, so the
  // held list of step next_step + 1 is the first that shows them all.
  //
  // Without `known`: until that step is integrated the server sends no summary (one
  // built on an older held list could name as held a separator the device dropped,
  // "missing separator", or be older than the summary the device applied, "stale");
  // from it on, the record restarts from that held list alone, with none of this
  // Server's earlier summaries in flight (the session discards those it had not sent).
  //
  // With `known`: the caller vouches that the device has received every summary that
  // the server whose record this continues sent it, in order, and gets the rest of
  // them (those it handed over) before this Server's (net/session.h, Session::Attach):
  // the device then holds what that record modelled, and `known` is the newest of
  // those summaries (server_step -1: none; the device's held lists alone tell what it
  // holds). Applying a summary leaves the device holding exactly its separators and
  // the variables that arrived after its step, whatever it applied before, so the
  // record continues from `known` as if this Server had built it: no wait, `known` in
  // flight, and no summary of a step <= known.server_step (the device has a newer one
  // coming). A summary of that chain the device refuses, it would have refused from the
  // old server too, and what this Server builds on it fares as the old server's would.
  //
  // A summary of a cycle during which a resume came is not returned (it was built on
  // the record the resume replaces). All this only where the record decides what a
  // summary carries: spatial separators (reloads) and SE(3) devices (landmarks:
  // reloads, and the values a held landmark goes without). A temporal SE(2) summary's
  // separators are the W newest poses, which every drop keeps, so it needs no record
  // and goes as soon as the replay allows (one the device finds older than its last is
  // refused as stale, harmlessly, and counted late). Returns whether the record
  // matters (false: nothing changes).
  struct KnownSummary {
    int server_step = -1;
    std::vector<Key> separators;
  };
  bool DeviceResumed(int next_step, std::optional<KnownSummary> known = std::nullopt);
  // Whether the record decides what a summary carries (DeviceResumed's return).
  bool RecordDecidesSummaries() const {
    return options_.policy == SeparatorPolicy::kSpatial || type_ == VariableType::kPose3;
  }

  const GraphProblem& problem() const { return problem_; }
  int last_step() const { return last_step_; }

 private:
  // Θh, the historic variables (those not in `on_device`, in arrival order), the
  // factors Zh that touch them, and every variable those factors touch.
  struct History {
    std::vector<Key> variables;
    std::vector<FactorId> factors;  // ascending
    std::vector<Key> touched;       // ascending
  };
  static History HistoryOutside(const GraphProblem& problem,
                                const std::vector<Key>& arrival_order,
                                const std::set<Key>& on_device);
  // Adds a step's variables (the first ever is the gauge) and the edges whose
  // variables exist to `problem`: the same for the back end's graph and the front
  // end's copy. Appends the new keys to `arrival_order` and the new edges' factors.
  void AddToGraph(const StepMessage& step, GraphProblem* problem,
                  std::vector<Key>* arrival_order,
                  std::vector<std::pair<FactorId, Edge>>* factors) const;
  void Integrate(const StepMessage& step);
  // Front end: applies what the back end published since the last call.
  void SyncFrontEnd();
  Status Summarize(SummaryMessage* summary, ServerCycleSummary* cycle);
  // Whether `key` arrived in a step after the last summary's (unknown keys: no).
  bool ArrivedAfterLastSummary(Key key) const;
  // A marginal summary sends no value for a landmark separator outside the boundary
  // `boundary` that the device holds: no factor of the history touches it, so the
  // marginal does not need its linearization point, and the device re-triangulates it
  // from the observations it holds (SummaryMessage::separator_values).
  void OmitInteriorLandmarkValues(const std::vector<Key>& boundary,
                                  SummaryMessage* summary, ServerCycleSummary* cycle) const;
  std::optional<LoopClosurePackage> MakeLoopClosurePackage(const StepMessage& step);

  const VariableType type_;
  const ServerOptions options_;
  GraphProblem problem_;
  // The cycle's Levenberg-Marquardt, its system's layout kept from cycle to cycle.
  KeptSystemSolver solver_;
  mutable std::mutex pending_mutex_;  // guards pending_ (front end and back end)
  std::deque<StepMessage> pending_;
  std::vector<Key> arrival_order_;
  std::map<Key, int> arrival_step_;
  std::map<FactorId, Edge> edges_;  // measurement of every factor, for reloads
  std::set<Key> device_held_;  // the device's variables as the server models them
  std::set<Key> last_separators_;
  int last_summary_step_ = -1;
  // Whether the device is modeled to apply the last summary after the held list it
  // last reported (its drop rule and separators); false after a resume's restart.
  bool last_summary_in_flight_ = false;
  // DeviceResumed: the step whose held list the record restarts from (-1: none
  // pending), or the known summary the record continues from (taken by the next
  // cycle), and how many resumes came (a cycle's summary is returned only if none came
  // during it). Guarded by pending_mutex_.
  int resume_step_ = -1;
  std::optional<KnownSummary> resume_known_;
  int resume_generation_ = 0;
  // After a resume with a known summary: no summary of a step <= this (back end).
  int no_summary_through_ = -1;
  int last_step_ = -1;

  // Early loop closure only. Back end -> front end, guarded by published_mutex_.
  std::vector<StepMessage> integrated_;  // this cycle's steps (back end's own)
  std::mutex published_mutex_;
  std::vector<StepMessage> published_steps_;
  std::vector<std::pair<Key, Eigen::VectorXd>> published_values_;
  // The front end's copy of the graph (front end's thread only).
  GraphProblem front_problem_;
  std::vector<Key> front_arrival_order_;
  int front_synced_step_ = -1;  // the newest step a finished cycle published
  int covered_packages_skipped_ = 0;
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SERVER_H_
