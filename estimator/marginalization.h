#ifndef CSSLAM_ESTIMATOR_MARGINALIZATION_H_
#define CSSLAM_ESTIMATOR_MARGINALIZATION_H_

#include <vector>

#include <ceres/cost_function.h>
#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "base/status.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// Stateless marginalization helpers (docs/marginalization.md).

// Linearizes `factors` of `problem` at its current values and eliminates the
// variables `eliminate` from their Gauss-Newton system H = JᵀJ, b = Jᵀr (Jacobians in
// each variable's tangent coordinates), keeping `keep`:
//   Λ = H_kk − H_ke H_ee⁻¹ H_ek,   g = b_k − H_ke H_ee⁻¹ b_e.
// Variables the factors touch that are in neither list, or are held constant, are
// treated as fixed. The Schur complement itself is formed in
// estimator/linear/schur_complement.h (sparse: one CHOLMOD factorization with the kept
// variables last; Λ may be only semi-definite). Fails (with a message) when H_ee is not
// positive definite, i.e. some eliminated variable is not determined by the factors
// given the kept ones.
Status MarginalizeSparse(const GraphProblem& problem, const std::vector<FactorId>& factors,
                         const std::vector<Key>& eliminate, const std::vector<Key>& keep,
                         LinearizedMarginal* marginal);

// A marginal's keys (`keys`), their types and its linearization point (their current
// values in `problem`): the header every marginalization above fills.
void SetMarginalHeader(const GraphProblem& problem, const std::vector<Key>& keys,
                       LinearizedMarginal* marginal);

// The same marginal through the covariance (CovarianceSchurComplement), for a few kept
// variables of a large, positive-definite system (early loop-closure priors): stable
// where Λ is tiny next to H_kk, where the Schur complement loses it to cancellation.
// Fails unless H is positive definite.
Status MarginalizeThroughCovariance(const GraphProblem& problem,
                                    const std::vector<FactorId>& factors,
                                    const std::vector<Key>& eliminate,
                                    const std::vector<Key>& keep,
                                    LinearizedMarginal* marginal);

// The same computed densely (a reference for tests and for the device's small
// local marginalizations).
Status MarginalizeDense(const GraphProblem& problem, const std::vector<FactorId>& factors,
                        const std::vector<Key>& eliminate, const std::vector<Key>& keep,
                        LinearizedMarginal* marginal);

// Which directions of a prior an eigenvalue floor raises (MakeMarginalCost).
enum class FloorScope {
  // Those that carry information (above the rank cut); the null ones stay free.
  kInformedDirections,
  // Every direction among the coordinates the prior informs: its null directions are
  // held weakly at x̄ too (FloorMarginalOnAllDirections). Why (SE(3) devices): a
  // spatial summary's null directions are flat only to first order, and a device's
  // solve slid metres along them (bench/RESULTS.md, "Right in 3D, second round").
  kAllDirections,
};

// R and r₀ with RᵀR = Λ and Rᵀr₀ = g for a marginal's prior, from an
// eigen-decomposition: directions with eigenvalue at most `relative_threshold` times
// the largest carry no information and are dropped (Λ is only semi-definite when part
// of the history reaches the gauge through the kept variables alone). A well-conditioned Λ (nothing near the cut) takes its Cholesky
// factor instead (R upper triangular). Returns false when Λ carries no information.
// `projected` (optional) gets the marginal as R and r₀ carry it (RᵀR, Rᵀr₀), formed
// from what was dropped: Λ − V_d diag(λ_d) V_dᵀ and g − V_d V_dᵀ g (the marginal itself
// for a Cholesky factor). Why not RᵀR: n² rank flops against n² d for the few dropped
// directions d; it was 40 ms of a device's 70 ms application of M3500's
// 471-dimensional summary prior.
// `relative_floor` τ (>= 0): on the Jacobi-scaled Λ̃ = SΛS, S = diag(Λ)^(-1/2) (unit
// free: its diagonal is 1 whatever the units of metres and radians), the eigenvalues
// below τ are raised to τ on Λ̃'s range (the dropped directions stay free), mapped back
// by S⁻¹; g keeps its part along the raised directions. Why: a summary's model of the
// history holds only near x̄, and its weakest directions (a whole boundary moving
// together: on parking-garage 1e-8 of the largest eigenvalue) let a device's solve
// slide metres along them to a minimum that the exact history does not have (issue
// 21); the floor bounds how far a force moves it there and changes no gradient at x̄,
// so zero lag stays exact (docs/marginalization.md §5). A Λ whose Λ̃ − τI has a
// Cholesky factor is unchanged (the routes above); else the eigen-decomposition of Λ̃
// takes the cut's place too. (The floor on every direction, FloorScope::kAllDirections,
// is MakeMarginalCost's, without R.)
bool SquareRootOfMarginal(const LinearizedMarginal& marginal, double relative_threshold,
                          Eigen::MatrixXd* sqrt_information, Eigen::VectorXd* offset,
                          LinearizedMarginal* projected = nullptr,
                          double relative_floor = 0.0);

// Whether Λ is symmetric positive semi-definite within a relative tolerance.
bool IsPositiveSemiDefinite(const Eigen::MatrixXd& information, double relative_tolerance);

// The prior factor of `marginal` (a MarginalPriorCost, owned by the caller), or null
// when it carries no information or its square root is not finite (finite entries
// that overflow: logged): the marginal as its square root carries it
// (SquareRootOfMarginal's `projected`: rank-truncated, g on the kept eigenspace,
// floored), without a second eigen-decomposition; the square root itself is dropped
// (MarginalPriorCost takes its own only if Ceres evaluates it). A floor on every
// direction (τ > 0, kAllDirections: the null directions among the informed coordinates
// raised too, nothing dropped there, g kept whole on them) is formed without R at all,
// from the eigenpairs below the floor (FloorMarginalOnAllDirections).
// `projected` (optional) gets a copy of that marginal.
ceres::CostFunction* MakeMarginalCost(const LinearizedMarginal& marginal,
                                      double relative_threshold,
                                      LinearizedMarginal* projected = nullptr,
                                      double relative_floor = 0.0,
                                      FloorScope scope = FloorScope::kInformedDirections);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_MARGINALIZATION_H_
