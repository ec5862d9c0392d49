#ifndef CSSLAM_OFFLOAD_DEVICE_SOLVER_H_
#define CSSLAM_OFFLOAD_DEVICE_SOLVER_H_

#include <cstdint>
#include <functional>
#include <set>
#include <unordered_set>
#include <vector>

#include <ceres/solver.h>

#include "estimator/core_condensation.h"
#include "estimator/window_solver.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// What a step's solve does when a kept core variable rotates past
// DeviceSolverOptions::inline_relinearize_rotation_rad before the answer.
enum class InlineRelinearization {
  // The first solve converges on the old linearization; the core is relinearized and
  // the step solved again.
  kResolve,
  // The first solve ends at the first accepted step past the threshold, instead of
  // converging on the linearization about to be replaced; then as kResolve.
  kStopAndResolve,
  // The core is only recentered inside the one solve (CondensedCore::Recenter: the
  // point moved and the gradient formed there from the Jacobians at the old point, the
  // curvature and its factorization kept), and relinearized in full in RelinearizeAfterAnswer, after
  // the answer. It halves the dense rows' p99 on M3500 (6.6-6.8 -> 3.4-3.6 ms) for 3-6%
  // of their error (bench/RESULTS.md, "ninth round": the stale Jacobians move the answer).
  kRecenter,
};

// The device's per-step solve. After a marginal summary the window splits into a core
// (the summary's separators, the edges among them and the summary's priors, frozen at
// the server's estimate: CondensedCore) and the live part (every other factor: the
// edges of newer steps, loop-closure packages, local priors). Each step solves only
// the live factors' variables plus the core variables they touch (T), with the core
// condensed onto T as one small dense prior; T grows as newer factors reach further
// into the core, and the condensed prior is updated then (from one factorization of
// the core per linearization). The live part is solved by WindowSolver with that
// prior added to its system as it is. The core variables
// outside T keep the server's values (their conditional mean given T moves with T,
// but nothing reads it before the next summary replaces them). Without a core
// (fixed-lag, baseline, before the first summary, or after a core variable was
// removed by the local marginalization), the whole window is solved as before.
// bench/RESULTS.md, "Performance (ISSUE 6)", has the measurements behind the options.
struct DeviceSolverOptions {
  // When a kept core variable has rotated this far from the core's linearization
  // point, the core is relinearized there (CondensedCore::Relinearize); <= 0 never.
  double relinearize_rotation_rad = 0.003;
  // WindowSolver's first trust-region radius. Why not Ceres' 1e4: the device's
  // problems have nearly flat directions (the history's weak gauge in the prior), and
  // from 1e4 LM creeps along them for its whole iteration budget; almost undamped, it
  // takes the Gauss-Newton step at once (rejected steps still shrink the radius).
  // Measured on M3500 temporal: 3-4 iterations instead of 10, 0.2815 m against 0.2858.
  double live_initial_radius = 1e10;
  // WindowSolverOptions::reuse_factorization_below for the live solve.
  double live_reuse_factorization_below = 0.1;
  // Relinearizations run in RelinearizeAfterAnswer, after the step's answer, unless a kept variable
  // rotated more than this within the step's solve (a loop closure moved the window):
  // then the step is relinearized and solved again before its answer (bench/RESULTS.md,
  // "Device per-step solve, fifth round"); <= 0: never inline.
  double inline_relinearize_rotation_rad = 0.01;
  InlineRelinearization inline_relinearization = InlineRelinearization::kStopAndResolve;
  // RelinearizeCoreAtLiveEstimate: right after a summary, one solve of the live part and the core relinearized
  // where it puts the kept variables, off the steps' solves. Why: the core is set at
  // the server's estimate, which the device's newer factors pull away from, so without
  // it the first step after a summary relinearized inline (57 of M3500 temporal's 81).
  bool relinearize_core_after_summary = true;
  // The condensed prior onto T as the live solve sees it: floored at this on every
  // direction of its unit-diagonal form (FloorMarginalOnAllDirections: FloorScope::
  // kAllDirections from the eigenpairs below the floor; after a recentering, which
  // keeps Λ_T, from the last floor's Λ'); 0: as condensed. Why: condensing concentrates
  // the core's weak directions on T (on parking-garage 1e-7 of the largest eigenvalue),
  // flat in the frozen model but not in the factors it stands for, and the live solve
  // slid metres along them where the whole window's solve did not (bench/RESULTS.md,
  // "Right in 3D, second round").
  double condensed_prior_floor = 0.0;
};

class DeviceSolver {
 public:
  explicit DeviceSolver(const DeviceSolverOptions& options);
  ~DeviceSolver();

  // Sets a new core right after a summary is applied: `separators` (held),
  // `edge_factors` (the edges among them) and `prior_factors` (the summary's prior
  // factors in `problem`, replaced by `priors`: the marginals they came from as the
  // factors carry them, rank-truncated with g projected on the kept eigenspace (so
  // that directions without information move nothing: Device::AddPrior), linearized
  // at the separators' current values). The core is prepared here, off
  // the steps' solves: its model factorized and condensed onto the core variables
  // that the factors held already touch. On failure, no core.
  void SetCore(const GraphProblem& problem, const std::vector<Key>& separators,
               const std::vector<FactorId>& edge_factors,
               const std::vector<FactorId>& prior_factors,
               const std::vector<const LinearizedMarginal*>& priors);
  // After SetCore, before the next step (relinearize_core_after_summary): solves the live part once with
  // `options` and relinearizes the core if a kept variable rotated past
  // relinearize_rotation_rad, so that the next step starts from a core linearized at
  // the device's own estimate.
  void RelinearizeCoreAtLiveEstimate(GraphProblem* problem, const ceres::Solver::Options& options);
  // Forgets the core (full solves until the next SetCore).
  void ClearCore();
  // A variable is about to leave the problem: a core variable ends the core.
  void OnRemoveVariable(Key key);
  bool has_core() const { return !core_.empty(); }
  int kept_core_variables() const { return static_cast<int>(kept_.size()); }
  int relinearizations() const { return relinearizations_; }
  // Wall time (s) of every core relinearization (or recentering) so far, and of the
  // dense factorizations inside them; a step's share is the difference around it.
  double relinearization_time_s() const { return relinearization_time_s_; }
  double dense_factorization_time_s() const { return core_.dense_factorization_time_s(); }

  // Solves `problem` (condensed when there is a core) with `options`. `answered`: the
  // variables whose estimates are read after the solve. When some lie in the core and
  // no newer factor touches it (zero lag: the summary covers the step), the whole
  // problem is solved: condensing would leave them at x̄ even where the core's own
  // model moves them.
  void Solve(GraphProblem* problem, const ceres::Solver::Options& options,
             WindowSolverSummary* summary, const std::vector<Key>& answered = {});
  // After the step's answer has been read: relinearizes the core if the step only
  // recentered it (kRecenter) or a kept variable rotated past
  // relinearize_rotation_rad. True when it did.
  bool RelinearizeAfterAnswer(GraphProblem* problem);

  // The core's marginal onto T as condensed (empty without a core), and as the live
  // solve sees it (floored when condensed_prior_floor > 0).
  const LinearizedMarginal& condensed_prior() const { return core_.kept(); }
  const LinearizedMarginal& live_prior() const;

  // Bytes of the core model and the condensed prior.
  std::int64_t Bytes() const;

 private:
  // One solve of the live factors, the condensed prior and their variables.
  // `stop_after_step`: WindowSolverOptions::stop_after_step.
  void SolveLive(GraphProblem* problem, const std::vector<FactorId>& live,
                 std::set<Key> variables, const ceres::Solver::Options& options,
                 WindowSolverSummary* summary,
                 const std::function<bool()>& stop_after_step = nullptr);
  // The whole problem (every factor and variable), no condensed prior.
  void SolveWhole(GraphProblem* problem, const ceres::Solver::Options& options,
                  WindowSolverSummary* summary);
  // The window solver on `factors` and `variables` plus `prior` (may be null).
  void SolveDirect(GraphProblem* problem, const std::vector<FactorId>& factors,
                   const std::vector<Key>& variables, const LinearizedMarginal* prior,
                   const ceres::Solver::Options& options, WindowSolverSummary* summary,
                   const std::function<bool()>& stop_after_step = nullptr);
  // Grows T to `kept` and updates the condensed prior; false on failure.
  bool Condense(const std::set<Key>& kept);
  // Relinearizes the core if a kept variable rotated too far (`recenter`: only
  // recenters it, when it is factorized); false on failure (the core is then cleared).
  bool RelinearizeIfNeeded(GraphProblem* problem, double threshold, bool recenter,
                           bool* relinearized);
  // Relinearizes (`recenter`: recenters, when factorized) the core now; false on
  // failure (the core is then cleared).
  bool RelinearizeCore(GraphProblem* problem, bool recenter);
  // Relinearizes the core in full if it was only recentered, else as above at
  // relinearize_rotation_rad.
  bool CompleteRelinearization(GraphProblem* problem, bool* relinearized);

  // After T or the core's point changed: the condensed prior the live solve sees
  // (core_.kept(), floored when condensed_prior_floor > 0).
  void RefreshLivePrior();
  // After Recenter (Λ_T kept, g_T and the point moved): the same prior as
  // RefreshLivePrior without a new floor, from the last one's Λ'. Why: the floor's
  // eigenpairs (28-35 ms at T's 600 dimensions) came twice per recentered step
  // (bench/RESULTS.md, "Right in 3D, seventh round").
  void RecenterLivePrior();

  // The largest rotation (rad) of a kept core variable away from the core's point.
  double KeptRotation(const GraphProblem& problem) const;

  const DeviceSolverOptions options_;
  WindowSolver window_;
  CondensedCore core_;
  std::unordered_set<FactorId> core_factors_;  // left out of the solve
  std::set<Key> kept_;                          // T; the core on T: core_.kept()
  LinearizedMarginal floored_kept_;             // core_.kept() floored (live_prior)
  bool live_prior_floored_ = false;             // floored_kept_ is a floor, not a copy
  int relinearizations_ = 0;
  double relinearization_time_s_ = 0.0;
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_DEVICE_SOLVER_H_
