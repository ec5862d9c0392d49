#ifndef CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_
#define CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_

#include <vector>

#include <Eigen/Core>

#include "estimator/linearized_marginal.h"

namespace csslam {

// Λ on the coordinates I it informs (a diagonal entry above 1e-12 of the largest),
// Jacobi-scaled: `scaled` = S Λ_II S with S = diag(`scale`) = diag(Λ_II)^(-1/2). The
// first step of both floors on every direction (this file's and SquareRootOfMarginal's
// FloorScope::kAllDirections), so that they floor the same matrix.
struct InformedBlock {
  std::vector<int> informed;  ///< I, ascending
  Eigen::VectorXd scale;      ///< S's diagonal, one per entry of I
  Eigen::MatrixXd scaled;     ///< S Λ_II S
};

// False (and `block` untouched) when nothing is informed. `information` is square.
bool ScaleInformedBlock(const Eigen::MatrixXd& information, InformedBlock* block);

// The marginal with its information floored on every direction: on the coordinates I
// that Λ informs (a diagonal entry above 1e-12 of the largest), every eigenvalue of the
// Jacobi-scaled Λ̃_II = S Λ_II S (S = diag(Λ_II)^(-1/2)) raised to at least
// `relative_floor` τ > 0; Λ's rows and columns outside I and g outside I set to zero, g
// on I kept. The same matrix as SquareRootOfMarginal's `projected` with that floor and
// FloorScope::kAllDirections (estimator/marginalization.h says why a floor), formed as
//   Λ_II + S⁻¹ V (τ − diag(λ)) Vᵀ S⁻¹
// from the eigenpairs (λ, V) of Λ̃_II below τ only, and a Λ whose scaled Λ̃ − τI has a
// Cholesky factor returned as it is. Why not SquareRootOfMarginal: it takes all of Λ̃'s
// eigenvectors and forms RᵀR, six n³ flops and more for a floor that moves a few
// directions; a device floors its condensed prior (up to 600 dimensions) inside its step
// (bench/RESULTS.md, "Right in 3D, fifth round").
// `constant` (optional): ½ g_Iᵀ Λ'_II⁻¹ g_I of the floored Λ', the constant c that makes
// its prior factor's minimum 0 (MarginalPriorCost; ½‖r₀‖² of SquareRootOfMarginal's
// square root), from one Cholesky factor of the floored scaled block (every eigenvalue
// at least τ, so it has one). Why: MakeMarginalCost needs Λ', g and c, not R, and the
// device's dense summary prior on grid3d (1,800 dimensions) took 1.9-3 s for R's whole
// eigen-decomposition (bench/RESULTS.md, "Right in 3D, sixth round").
// False (and `floored`, `constant` untouched) when τ is not positive and finite, Λ is
// not square and finite, nothing is informed or the eigen-decomposition fails.
bool FloorMarginalOnAllDirections(const LinearizedMarginal& marginal, double relative_floor,
                                  LinearizedMarginal* floored, double* constant = nullptr);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_
