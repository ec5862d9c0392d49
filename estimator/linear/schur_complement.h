#ifndef CSSLAM_ESTIMATOR_LINEAR_SCHUR_COMPLEMENT_H_
#define CSSLAM_ESTIMATOR_LINEAR_SCHUR_COMPLEMENT_H_

#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "base/status.h"
#include "estimator/linear/sparse_cholesky.h"

namespace csslam {

// Every Schur complement of the project is formed here. For a symmetric
// H = [H_ee H_ek; H_ke H_kk] with the gradient b = [b_e; b_k], eliminating e gives
//   Λ = H_kk − H_ke H_ee⁻¹ H_ek,   g = b_k − H_ke H_ee⁻¹ b_e.

// The sparse route (the server's marginal): CHOLMOD factors the whole system (full
// symmetric `hessian`, e its leading `eliminated` dimensions) ordered with k last (AMD
// on e), so one factorization yields both terms: Λ = H_kk − L₂₁L₂₁ᵀ and g = b_k − L₂₁y₁
// with L₁₁y₁ = P b_e. H_kk is shifted by a multiple of I so that it factors even when Λ
// is only semi-definite (spatial separators); L₂₁ does not depend on it. Fails (naming
// the column) when H_ee is not positive definite.
Status SparseSchurComplement(const Eigen::SparseMatrix<double>& hessian,
                             const Eigen::VectorXd& gradient, int eliminated,
                             Eigen::MatrixXd* information, Eigen::VectorXd* reduced_gradient);

// Through the covariance (a few kept variables of a large, positive-definite system:
// early loop-closure priors): one CHOLMOD factorization of all of H, Σ_kk = (H⁻¹)_kk
// from |k| solves, Λ = Σ_kk⁻¹ on Σ_kk's eigenvalues floored at a relative 1e-12,
// g = Λ (H⁻¹b)_k. Stable where Λ is tiny next to H_kk (an old pose far from the gauge),
// where the Schur complement loses it to cancellation. Fails unless H is positive
// definite.
Status CovarianceSchurComplement(const Eigen::SparseMatrix<double>& hessian,
                                 const Eigen::VectorXd& gradient, int eliminated,
                                 Eigen::MatrixXd* information,
                                 Eigen::VectorXd* reduced_gradient);

// The dense route (a reference, and small local marginalizations): LLᵀ of H_ee.
Status DenseSchurComplement(const Eigen::MatrixXd& hessian, const Eigen::VectorXd& gradient,
                            int eliminated, Eigen::MatrixXd* information,
                            Eigen::VectorXd* reduced_gradient);

// The two terms of a Schur complement read off a simplicial LLᵀ factor (final_ll) of
// P H Pᵀ whose leading `eliminated` columns are the eliminated variables (any trailing
// block, shifted as needed to factor: L₁₁ and L₂₁ do not depend on it). On entry
// *permuted_gradient is P b; on return its leading part is y₁ (L₁₁y₁ = P b_e) and its
// trailing part b_k − L₂₁y₁. `kept[r − eliminated]` is the index in `lower` of the
// factor's trailing row r, or -1 for a row L₂₁ leaves empty (a variable no eliminated
// one reaches), which is skipped; `lower`'s lower triangle gets += L₂₁L₂₁ᵀ on the
// mapped rows. Why a function: the server reads its marginal off the factor its kept
// system analyzed once for the cycle (KeptSystemSolver::Marginal), the sparse route
// off its own.
void AccumulateSchurTerms(const SparseCholesky::Columns& l, int eliminated, const int* kept,
                          Eigen::VectorXd* permuted_gradient, Eigen::MatrixXd* lower);

// Cᵀ A⁻¹ C with A factored by `a` (C dense: the coupling of A's variables to others,
// a gradient column beside it where one is wanted): the update a Schur complement
// subtracts.
Eigen::MatrixXd SchurUpdate(SparseCholesky& a, const Eigen::MatrixXd& coupling);

// lower(D, D) −= Cᵀ A⁻¹ C on the columns `columns` of a dense trailing block D (its lower
// triangle), with C those columns' coupling to A (sparse: a few entries per column) and
// `solved` = A⁻¹ C (by whichever factor of A; the caller keeps it for later partial
// solves).
void SubtractSchurUpdate(const Eigen::SparseMatrix<double>& coupling,
                         const std::vector<int>& columns, const Eigen::MatrixXd& solved,
                         Eigen::MatrixXd* lower);

// The Schur complement read off a Cholesky factor's trailing block: when L Lᵀ = H with
// the eliminated variables first, L_kk L_kkᵀ = H_kk − H_ke H_ee⁻¹ H_ek (plus whatever
// shift the trailing block was factored with). `trailing` is L_kk (only its lower
// triangle is read); the result is symmetric and whole. Why: the factorization has just
// formed that sum, so reading it back costs one triangular product (the server's
// marginal on its kept layout, the device's kept prior when T is the trailing block).
Eigen::MatrixXd TrailingFactorProduct(const Eigen::MatrixXd& trailing);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_SCHUR_COMPLEMENT_H_
