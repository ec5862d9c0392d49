#ifndef CSSLAM_ESTIMATOR_KEPT_SYSTEM_SOLVER_H_
#define CSSLAM_ESTIMATOR_KEPT_SYSTEM_SOLVER_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "base/status.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

struct KeptSystemSolverOptions {
  int max_iterations = 20;  ///< steps (each one factorization) per Solve()
  double function_tolerance = 1e-10;   ///< |Δcost| <= tol · cost ends the solve
  double gradient_tolerance = 1e-12;   ///< max-norm of the tangent gradient
  double parameter_tolerance = 1e-12;  ///< |δ| <= tol · (|x| + tol)
  // Ceres' meaning: the damping is diag(H) / radius; it grows 3x per good step and
  // shrinks by 2, 4, 8... on rejected ones (ServerOptions explains the default).
  double initial_trust_region_radius = 1e12;

  bool IsValid(std::string* error) const;
};

struct KeptSystemSolverSummary {
  double initial_cost = 0.0;  ///< ½ Σ‖r‖² before the solve
  double final_cost = 0.0;
  int iterations = 0;          ///< steps computed (successful + rejected)
  int successful_steps = 0;
  int analyses = 0;            ///< symbolic analyses this solve (0: pattern reused)
  int reused_factors = 0;      ///< steps computed with the previous step's factor
  int factorizations = 0;      ///< numeric factorizations (failed ones included)
  double linearize_time_s = 0.0;  ///< residuals, Jacobians and H assembly
  double layout_time_s = 0.0;     ///< the kept layout's (re)build: block AMD, slots
  double factor_time_s = 0.0;     ///< CHOLMOD numeric factorizations and solves
  double analysis_time_s = 0.0;   ///< ... of which symbolic analyses
  double total_time_s = 0.0;
  // The returned values' cost and gradient are finite and H is linearized there (every
  // exit but a residual that cannot be evaluated): they are a solution, Marginal works.
  bool usable = false;
  std::string termination;
};

// Levenberg-Marquardt over every factor and free variable of a GraphProblem (the
// server's whole history), as Ceres' trust-region LM on sparse normal Cholesky does,
// but keeping between solves what Ceres rebuilds on every Solve: the variables' column
// layout, the pattern of H = JᵀJ with each factor's slots in it, and CHOLMOD's
// symbolic analysis (estimator/linear/sparse_cholesky.h). Why: the server solves a
// problem that only grows, 3-4 steps per cycle from a warm start, and Ceres' per-solve
// preprocessing and evaluation were a large part of a cycle. Variables and factors may
// only be added between solves (anything else rebuilds the layout); their values and
// constness are read from the problem. Gradients and costs are exact at every step, so
// the optimum is the batch one (the same problem as Ceres').
class KeptSystemSolver {
 public:
  explicit KeptSystemSolver(const KeptSystemSolverOptions& options);
  ~KeptSystemSolver();
  KeptSystemSolver(const KeptSystemSolver&) = delete;
  KeptSystemSolver& operator=(const KeptSystemSolver&) = delete;

  // Solves `problem` in place (its values), warm-started from them.
  KeptSystemSolverSummary Solve(GraphProblem* problem);

  // The marginal, eliminating the free variables `eliminate` onto the free variables
  // `keep` (keys in that order; other variables held fixed), of the Gauss-Newton
  // system at the values the last Solve returned (still the problem's: checked) of
  // every factor but `excluded`. Why: the server's marginal is the history's part of
  // the system its cycle has just linearized; only the few factors it leaves out
  // (those among the separators) are evaluated again, to take their part away. On the
  // kept layout: H and b ordered by CAMD on the block pattern (the eliminated blocks
  // first), the eliminated and kept blocks' rows and columns alone copied out in that
  // order and factored once. Fails naming a variable that is not a free one of the solved problem
  // or is listed twice, an unknown factor, a problem changed since the Solve, or
  // eliminated variables the factors do not determine (naming the column).
  Status Marginal(const GraphProblem& problem, const std::vector<Key>& eliminate,
                  const std::vector<Key>& keep, const std::vector<FactorId>& excluded,
                  LinearizedMarginal* marginal);

  // The kept system's memory: H's pattern and values, the factors, the slots.
  std::int64_t Bytes() const;

 private:
  struct Layout;
  const KeptSystemSolverOptions options_;
  std::unique_ptr<Layout> layout_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_KEPT_SYSTEM_SOLVER_H_
