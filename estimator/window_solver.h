#ifndef CSSLAM_ESTIMATOR_WINDOW_SOLVER_H_
#define CSSLAM_ESTIMATOR_WINDOW_SOLVER_H_

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "base/status.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

struct WindowSolverOptions {
  int max_iterations = 10;  ///< linear solves, successful or not (Ceres' count)
  // Early exit: an accepted step that changes the cost by less than this fraction of
  // it, or moves the variables by less than this fraction of their norm, ends the
  // solve (Ceres' function and parameter tolerances). Why not Ceres' 1e-12: the
  // device's iterations are its real-time cost, and a step of 1e-9 of the values
  // (micrometres on a map of kilometres) changes no answer, and the device's problems
  // have nearly flat directions along which LM otherwise creeps for all its iterations.
  double function_tolerance = 1e-8;
  double parameter_tolerance = 1e-8;
  double initial_trust_region_radius = 1e4;  ///< Ceres' default
  // After an accepted step no larger than this (max-norm, tangent units: rad, m) the
  // next step is solved with the factor of the previous point's system and this
  // point's gradient (a chord step); larger steps, and rejected chord steps, factor
  // again. Why: the factorization is most of an iteration (the dense prior block),
  // and near the optimum the Hessian barely moves, so the chord steps converge about
  // as fast to the same point (the gradient is always the current one). 0: factor
  // every iteration, as Ceres does.
  double reuse_factorization_below = 0.0;
  // A prior block of at least this many tangent dimensions is factored dense, as the
  // Schur complement of the sparse rest (Eigen's LLT), instead of inside CHOLMOD's
  // factorization of the whole system. Why: CHOLMOD's simplicial factorization of a
  // dense block runs at about 1 GFlop/s here, Eigen's blocked LLT several times
  // faster (M3500's condensed priors: 100-170 dense dimensions). <= 0: never.
  int min_dense_dimension = 24;
  // Called after each accepted step; true ends the solve there (WindowSolverSummary::
  // stopped). Why: a caller that will change the problem once the variables have moved
  // far enough (the device relinearizing its core) need not converge the old one.
  // It may also change the prior's gradient and linearization point in place (not its
  // keys, types or information) and return false: the solve goes on with that model,
  // linearized at the current point (the device recentering its core).
  std::function<bool()> stop_after_step;

  // True when every field is in range; otherwise false with the reason in *error.
  bool IsValid(std::string* error) const;
};

struct WindowSolverSummary {
  int iterations = 0;             ///< linear solves
  int successful_iterations = 0;
  int factorizations = 0;
  double initial_cost = 0.0;      ///< ½Σ‖r‖² + the prior's ½δᵀΛδ + gᵀδ
  double final_cost = 0.0;
  bool converged = false;         ///< ended on a tolerance, not the iteration budget
  bool stopped = false;           ///< ended by WindowSolverOptions::stop_after_step
  // The prior's trailing block factored dense (a Schur complement by Eigen's LLT), in
  // tangent dimensions; 0: CHOLMOD factored the whole system.
  int dense_dimension = 0;
  // Wall time by part (s), as Ceres' Solver::Summary reports it: where a step's
  // latency goes (bench/RESULTS.md's breakdowns).
  double setup_time_s = 0.0;          ///< layout, ordering and pattern (System::Setup)
  double analysis_time_s = 0.0;       ///< CHOLMOD's symbolic analysis, or the pattern check
  double linearization_time_s = 0.0;  ///< residuals, Jacobians, gradient and Hessian
  double evaluation_time_s = 0.0;     ///< cost only, at candidate points
  double factorization_time_s = 0.0;  ///< numeric factorizations
  double linear_solve_time_s = 0.0;   ///< triangular solves and the model's decrease
  double total_time_s = 0.0;

  // One line: iterations, factorizations, cost before and after, why it ended, time.
  std::string BriefReport() const;
};

// The device's window solver: Levenberg-Marquardt (Ceres' trust-region strategy:
// damping diag(H)/radius, radius grown on good steps, shrunk on rejected ones) over some
// factors of a GraphProblem plus one quadratic prior ½δᵀΛδ + gᵀδ (δ = x ⊟ x̄ per block,
// a LinearizedMarginal), assembled straight into one sparse upper-triangular system
// (FactorAssembly's terms into its pattern's slots) and factored by BlockCholesky (the
// prior's dense block apart). Prior factors among the factors (MarginalPriorCost: the
// summary's and the local priors of a whole-window solve) are added as their marginals
// too, JᵀΛJ in the sparse pattern, never through their square roots. The variables met
// and the factors read are kept from one solve to the next (while the problem only
// grows, GraphProblem::reshapes); the layout is the one a fresh solver would build. Why not Ceres with the priors as square-root residuals: a prior
// is a dense block over up to a few hundred tangent dimensions whose JᵀJ Ceres re-forms
// in every iteration although Λ is constant; here it is added as it is, and the
// symbolic analysis is kept while the pattern holds. The priors' Jacobians are those of
// the Minus map (PriorTerm). Landmark windows stay on Ceres (its Schur ordering
// eliminates the landmarks first): DeviceSolver chooses.
class WindowSolver {
 public:
  WindowSolver();
  ~WindowSolver();
  WindowSolver(const WindowSolver&) = delete;
  WindowSolver& operator=(const WindowSolver&) = delete;

  // Minimizes over the non-constant `variables` of `problem` (written back) the cost of
  // `factors` (each touching only `variables`) plus `prior` (may be null or empty; its
  // keys among `variables`). Fails only on a factor that cannot be evaluated at the
  // starting values; a system that is not positive definite counts as a rejected step.
  Status Solve(GraphProblem* problem, const std::vector<FactorId>& factors,
               const std::vector<Key>& variables, const LinearizedMarginal* prior,
               const WindowSolverOptions& options, WindowSolverSummary* summary);
  // (CHECKs options.IsValid: invalid options are a programmer error.)

  // Symbolic analyses so far: a solve whose system has the last analyzed pattern
  // reuses that analysis.
  int analyses() const;

 private:
  struct Workspace;
  std::unique_ptr<Workspace> workspace_;  // CHOLMOD's common, buffers, kept across solves
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_WINDOW_SOLVER_H_
