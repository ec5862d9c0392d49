#ifndef CSSLAM_OFFLOAD_DEVICE_SOLVER_H_
#define CSSLAM_OFFLOAD_DEVICE_SOLVER_H_

#include <cstdint>
#include <map>
#include <memory>
#include <set>
#include <unordered_set>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/manifold.h>
#include <ceres/solver.h>

#include "estimator/core_condensation.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// The device's per-step solve. After a marginal summary the window splits into a core
// (the summary's separators, the edges among them and the summary's priors, frozen at
// the server's estimate: CondensedCore) and the live part (every other factor: the
// edges of newer steps, loop-closure packages, local priors). Each step solves only
// the live factors' variables plus the core variables they touch (T), with the core
// condensed onto T as one small dense prior; T grows as newer factors reach further
// into the core, and the condensed prior is recomputed then. The core variables
// outside T keep the server's values (their conditional mean given T moves with T,
// but nothing reads it before the next summary replaces them). Without a core
// (fixed-lag, baseline, before the first summary, or after a core variable was
// removed by the local marginalization), the whole window is solved as before.
class DeviceSolver {
 public:
  // `relinearize_rotation_rad`: when a kept core variable has rotated this far from the
  // core's linearization point, the core is relinearized there (CondensedCore::
  // Relinearize) and the step solved again; <= 0 never.
  DeviceSolver(double prior_rank_threshold, double relinearize_rotation_rad);
  ~DeviceSolver();

  // Sets a new core right after a summary is applied: `separators` (held),
  // `edge_factors` (the edges among them) and `prior_factors` (the summary's prior
  // factors in `problem`, replaced by `priors`, the marginals they came from,
  // linearized at the separators' current values). On failure, no core.
  void SetCore(const GraphProblem& problem, const std::vector<Key>& separators,
               const std::vector<FactorId>& edge_factors,
               const std::vector<FactorId>& prior_factors,
               const std::vector<const LinearizedMarginal*>& priors);
  // Forgets the core (full solves until the next SetCore).
  void ClearCore();
  // A variable is about to leave the problem: a core variable ends the core.
  void OnRemoveVariable(Key key);
  bool has_core() const { return !core_.empty(); }
  int kept_core_variables() const { return static_cast<int>(kept_.size()); }
  int relinearizations() const { return relinearizations_; }

  // Solves `problem` (condensed when there is a core) with `options`. `answered`: the
  // variables whose estimates are read after the solve. When some lie in the core and
  // no newer factor touches it (zero lag: the summary covers the step), the whole
  // problem is solved: condensing would leave them at x̄ even where the core's own
  // model moves them.
  void Solve(GraphProblem* problem, const ceres::Solver::Options& options,
             ceres::Solver::Summary* summary, const std::vector<Key>& answered = {});

  // Bytes of the core model and the condensed prior.
  std::int64_t Bytes() const;

 private:
  // One solve of the live factors, the condensed prior and their variables.
  void SolveLive(GraphProblem* problem, const std::vector<FactorId>& live,
                 std::set<Key> variables, const ceres::Solver::Options& options,
                 ceres::Solver::Summary* summary);
  // Grows T to `kept` and recomputes the condensed prior; false on failure.
  bool Condense(const std::set<Key>& kept);
  const ceres::Manifold* ManifoldOf(VariableType type);

  // The largest rotation (rad) of a kept core variable away from the core's point.
  double KeptRotation(const GraphProblem& problem) const;

  const double prior_rank_threshold_;
  const double relinearize_rotation_rad_;
  CondensedCore core_;
  std::unordered_set<FactorId> core_factors_;  // left out of the solve
  std::set<Key> kept_;                          // T
  LinearizedMarginal kept_marginal_;            // the core on T
  std::unique_ptr<ceres::CostFunction> kept_prior_;
  std::map<VariableType, std::unique_ptr<ceres::Manifold>> manifolds_;
  int relinearizations_ = 0;
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_DEVICE_SOLVER_H_
