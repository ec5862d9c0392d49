#ifndef CSSLAM_OFFLOAD_DEVICE_H_
#define CSSLAM_OFFLOAD_DEVICE_H_

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "datasets/step_stream.h"
#include "estimator/graph_problem.h"
#include "estimator/marginalization.h"
#include "offload/device_solver.h"
#include "offload/messages.h"

namespace csslam {

// The default memory bound of a device with a server, in windows of W poses: the
// separators (spatial ones up to 2 W: the W nearest and the chain since the previous
// summary), the poses newer than the summary and the loop-closure packages' poses fit
// under it between summaries. At 3 W the +lc rows sat at the bound on parking-garage
// and grid3d W = 100 and marginalized every cycle (temporal+lc 0.379 m against 0.314 m
// at 4 W; bench/RESULTS.md, "Right in 3D, eighth round"). Session::DeviceHolds models it.
inline constexpr int kDefaultMemoryBoundWindows = 4;

struct DeviceOptions {
  enum class Mode {
    kFixedLag,  ///< no server: a fixed-lag smoother over the window
    kBaseline,  ///< summaries overwrite and fix the separators (SLAM-in-DB)
    kMarginal,  ///< summaries carry the dense marginal of the history
  };
  Mode mode = Mode::kMarginal;
  int window_size = 300;          ///< W: the fixed-lag smoother's window
  // The memory bound: above this many poses the oldest are marginalized locally
  // (landmarks with the last pose that observes them)
  // into a dense prior (fixed-lag behaviour when summaries stop), down to 90% of it
  // so that it does not happen every step. A fixed-lag device keeps exactly W. With
  // a server the device normally holds the separators and the poses newer than the
  // last summary; the headroom covers slow server cycles, after which the separators
  // of the next summary are still held. 0: W for fixed-lag, else
  // kDefaultMemoryBoundWindows W.
  int max_variables = 0;
  // Cap on the tangent dimension of the device's own prior (the local marginalization
  // above): a marginal on a larger blanket is sparsified into a Chow-Liu tree of unary
  // and pairwise pieces (estimator/sparsification.h, the server's +s), so no dense prior
  // the device makes itself exceeds the cap whatever the run. < 0 (default): the tangent
  // dimensions of W/6 poses (150 for SE(2) at W = 300: the widest cap measured to keep
  // M3500's accuracy, bench/RESULTS.md "Device memory"); 0: no cap, the prior is dense
  // on the whole blanket (up to the held poses' tangent dimensions).
  int max_local_prior_dimension = -1;
  int iterations_per_step = 10;   ///< Levenberg-Marquardt iterations per step
  double prior_rank_threshold = 1e-10;  ///< relative eigenvalue cut of priors
  // The eigenvalues of a summary's dense marginal (not of sparsified pieces),
  // Jacobi-scaled to a unit diagonal, are floored at this on the directions that
  // carry information (SquareRootOfMarginal's relative_floor: the model's weakest
  // directions hold only near x̄); 0: used as sent.
  double summary_prior_floor = 1e-3;
  // ... on which directions (FloorScope); kAllDirections also floors the core's
  // condensed prior onto T (DeviceSolverOptions::condensed_prior_floor). Unset: by the
  // manifold, kAllDirections on SE(3) devices and kInformedDirections on SE(2) ones,
  // as measured (bench/RESULTS.md, "Right in 3D, second round": on SE(2) it cost
  // M3500 spatial 0.113 -> 0.132 m; on SE(3) it took parking-garage W = 300 spatial
  // 0.66 -> 0.29 m and temporal 0.45 -> 0.38 m).
  std::optional<FloorScope> summary_prior_floor_scope;
  double psd_tolerance = 1e-8;    ///< relative tolerance of the PSD check
  int max_pending_edges = 2000;   ///< edges waiting for a variable (oldest dropped)
  // Solve each step with the last marginal summary's core condensed onto the
  // separators newer factors touch (offload/device_solver.h), instead of the whole
  // window with its dense prior.
  bool condense_core = true;
  // ... relinearizing that core when a variable the step solves has rotated this far
  // from the server's estimate (<= 0: never).
  double relinearize_rotation_rad = 0.003;
  // ... only for a dense summary prior of at least this many tangent dimensions: a
  // sparsified one (+s, no dense prior) is cheaper to solve whole than to condense.
  int condense_min_dimension = 1;
  // ... and settling the core right after each summary (DeviceSolver::RelinearizeCoreAtLiveEstimate: one live
  // solve and relinearization in the summary's application, not in the next step's),
  // on SE(2) devices only. Why not SE(3): measured worse there (parking-garage W = 100:
  // temporal 3.49 -> 3.78 m, spatial 1.39 -> 1.50, temporal+lc 1.92 -> 2.16; the extra
  // solve alone, without the relinearization, gave 3.57), while on M3500 every dense
  // row gained (bench/RESULTS.md, "seventh round").
  bool relinearize_core_after_summary = true;
  // ... and what a step's solve does when the core must be relinearized before its
  // answer (InlineRelinearization). Unset: by the manifold, as measured
  // (bench/RESULTS.md, "eighth round" and "kRecenter on SE(3) devices"): kStopAndResolve
  // on SE(2) (every M3500 dense row gained in accuracy and p99; kRecenter halves the
  // p99 there for 3-6% of error), kRecenter on SE(3) (every parking-garage, sphere2500
  // and grid3d row at W = 100 as accurate or more, and grid3d W = 300's dense p99 under
  // 100 ms).
  std::optional<InlineRelinearization> inline_relinearization;

  bool IsValid(std::string* error) const;
};

// The window solver's options a device of pose type `type` runs with: DeviceOptions'
// fields, with the unset ones and those measured on one manifold only chosen by `type`.
DeviceSolverOptions DeviceSolverOptionsFor(VariableType type, const DeviceOptions& options);

// The device's real-time answer to one step.
struct StepAnswer {
  int step = 0;
  std::map<Key, Eigen::VectorXd> new_poses;  ///< estimates of the step's poses
  double solve_time_s = 0.0;
  // Wall time spent applying summaries since the previous answer (the core's
  // preprocessing runs there, off the step's solve; 0 when none arrived).
  double summary_apply_time_s = 0.0;
  // Wall time of the work after the answer (DeviceSolver::RelinearizeAfterAnswer: the core's
  // relinearization), part of the step's compute but not of its answer's latency.
  double maintenance_time_s = 0.0;
  // Core relinearizations inside the step's solve (before its answer), and the kept
  // core variables T it solved with (DeviceSolver).
  int core_relinearizations = 0;
  int kept_core_variables = 0;
  // Of solve_time_s: those relinearizations' wall time, and the dense factorizations'
  // inside them (the summary prior's block, which no assembly can avoid).
  double relinearization_time_s = 0.0;
  double dense_factorization_time_s = 0.0;
  // The step's window solve: its iterations, factorizations and wall time by part
  // (WindowSolverSummary; `csslam_bench --perf` reports the parts' medians).
  WindowSolverSummary window;
  int variables = 0;
  int factors = 0;
};

// Why the device did not take a summary or package (offload/device_validation.cc).
enum class RejectionReason {
  kNone,
  kStale,                    // not newer than the applied summary
  kCovered,                  // a package an applied summary covers (nothing wrong)
  kMalformed,
  kNonFinite,
  kUnknownSeparator,
  kMissingSeparator,
  kMissingVariable,
  kNotPositiveSemiDefinite,
  kDisconnected,             // the separators do not reach the device's newest poses
  kUnexpected,               // a message the device's mode takes none of
};
// The reason's name, the prefix of its messages ("stale", "malformed", ...).
const char* RejectionReasonName(RejectionReason reason);

// A failed check: its kind and a message naming what and where.
struct Rejection {
  RejectionReason reason = RejectionReason::kNone;
  std::string message;
  bool ok() const { return reason == RejectionReason::kNone; }
};

struct SummaryOutcome {
  bool applied = false;
  RejectionReason rejection = RejectionReason::kNone;  ///< why not, when not applied
  std::string reason;                                  ///< the rejection's message
};

// The device (client) role: a deterministic state machine over a Ceres problem on
// its window. It never reads a clock or sleeps except to time its own solve.
class Device {
 public:
  Device(VariableType type, const DeviceOptions& options);
  // summary_prior_floor_scope, or the manifold's default (DeviceOptions).
  FloorScope SummaryPriorFloorScope() const;

  // Ingests a step: adds its poses (initial guesses composed from odometry) and
  // every edge whose variables it holds; returns the message to forward.
  StepMessage AddStep(const Step& step);
  // Applies or rejects a summary (docs/concepts.md, "Roles").
  SummaryOutcome ApplySummary(const SummaryMessage& summary);
  // Applies or rejects an early loop-closure package: its variables, factors and
  // prior are used until a summary covering its step arrives.
  SummaryOutcome ApplyLoopClosure(const LoopClosurePackage& package);
  // Solves a few iterations and answers the step's new poses.
  StepAnswer Solve(const Step& step);

  int summaries_applied() const { return summaries_applied_; }
  int packages_applied() const { return packages_applied_; }
  int summaries_rejected() const { return summaries_rejected_; }
  // Separators taken back at a summary's value after the memory bound marginalized
  // them (marginalized_at_).
  int separators_taken_back() const { return separators_taken_back_; }
  const std::map<std::string, int>& rejection_reasons() const { return rejections_; }
  const GraphProblem& problem() const { return problem_; }
  // Ids of the edges the device holds as factors now.
  std::vector<std::int64_t> HeldEdgeIds() const;
  // Bytes of estimator state held now: values, edge parameters, the priors (local,
  // summary and loop-closure ones) and the condensed solve's core (DeviceSolver::Bytes).
  std::int64_t EstimatorBytes() const;

 private:
  SummaryOutcome ApplySummaryUntimed(const SummaryMessage& summary);
  SummaryOutcome Reject(const Rejection& rejection);
  // Poses held (the memory bound counts poses; landmarks go with their observers).
  int NumPoses() const;
  bool IsDeviceType(VariableType type) const;
  VariableType TypeOfValue(const Eigen::VectorXd& value) const;
  // The checks of what the server sends (offload/device_validation.cc): ok() when
  // `value` fits variable `key`, ...
  Rejection ValidateValue(Key key, const Eigen::VectorXd& value) const;
  // "" when a received edge is well formed and fits the device's variables, else what
  // is wrong with it (its callers call it malformed).
  std::string ValidateEdge(const Edge& edge) const;
  Rejection Validate(const SummaryMessage& summary) const;
  Rejection ValidateMarginal(const LinearizedMarginal& marginal,
                             const std::set<Key>& separators) const;
  // Adds `marginal` as a prior factor (MakeMarginalCost: rank-cut and floored, held as
  // (Λ, g, x̄) once; false: it carries no information). `relative_floor`:
  // SquareRootOfMarginal's.
  bool AddPrior(const LinearizedMarginal& marginal, double relative_floor = 0.0,
                FloorScope scope = FloorScope::kInformedDirections);
  // Floats held by the prior factor `id` (its Λ, g and point).
  std::int64_t PriorFloats(FactorId id) const;
  bool TryAddEdge(const Edge& edge);
  void RetryPendingEdges();
  // Restores the edges a summary's drop took whose ends are both held again after the
  // summary with `separators` (separators, or newer than the summary): the server
  // leaves every factor among those out of the marginal, counting on the device.
  void RestoreDroppedEdges(const std::set<Key>& separators);
  // Moves landmark `key` to the minimum of the factors it has, every other variable of
  // them held at its value (a few Gauss-Newton steps; unchanged where they do not
  // constrain it): a separator landmark a summary sends no value for.
  void Retriangulate(Key key);
  // Removes `key` and every factor on it; the edges among those are appended to
  // `dropped` when it is given.
  void RemoveVariable(Key key, std::deque<Edge>* dropped = nullptr);
  void ClearPriors();
  // At the memory bound: the oldest poses into a local prior (AddStep of `step`).
  void MarginalizeOldest(int step);
  // Bounds dropped_edges_ (oldest out first); a variable that loses an edge there can
  // no longer be taken back (marginalized_at_).
  void TrimDroppedEdges();
  void UpdateGauge();
  // The core's priors: the summary's prior factors' marginals (priors_).
  void SetSolverCore(const SummaryMessage& summary);
  // The per-step solve's options (also the core's settling solve).
  ceres::Solver::Options StepSolverOptions() const;

  const VariableType type_;
  DeviceOptions options_;
  GraphProblem problem_;
  std::map<Key, int> arrival_step_;           // held variables -> step they came in
  std::unordered_map<std::int64_t, Edge> edges_;  // held edges by edge id
  std::unordered_map<FactorId, std::int64_t> edge_of_factor_;  // their factors
  std::deque<Edge> pending_edges_;
  // Edges removed with a variable that a summary dropped or the memory bound
  // marginalized (bounded like the pending ones): the variable may come back as a
  // separator (spatial reloads, or one a summary in flight still counts on).
  std::deque<Edge> dropped_edges_;
  // Variables the memory bound marginalized while every edge they lost is still in
  // dropped_edges_. A summary built before that step may name one as a held separator
  // (the server counted on the device's last report): the device takes it back at the
  // summary's value with those edges, instead of rejecting the summary (and, at the
  // bound, every later one: bench/RESULTS.md, "Right in 3D, eighth round"), unless a
  // variable newer than the summary went too (the summary does not cover it, and its
  // local prior would go). Entries go once a summary of a later step is applied.
  struct Marginalized {
    int at_step = 0;  // the AddStep that marginalized it
    int arrival = 0;  // the step it had come in with (arrival_step_)
  };
  std::map<Key, Marginalized> marginalized_at_;
  std::vector<FactorId> priors_;
  std::map<FactorId, int> loop_closure_priors_;  // factor -> package step
  std::set<Key> loop_closure_variables_;  // values in the server's frame already
  int last_summary_step_ = -1;
  Key first_pose_ = 0;
  bool has_first_pose_ = false;
  std::set<Key> fixed_separators_;  // baseline
  int summaries_applied_ = 0;
  int summaries_rejected_ = 0;
  int separators_taken_back_ = 0;
  int packages_applied_ = 0;
  std::map<std::string, int> rejections_;
  DeviceSolver solver_;
  double pending_apply_time_s_ = 0.0;  // for the next StepAnswer
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_DEVICE_H_
