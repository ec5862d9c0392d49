#ifndef CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_
#define CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_

#include <Eigen/Core>

#include "estimator/linearized_marginal.h"

namespace csslam {

// The marginal with its information floored on every direction: on the coordinates I
// that Λ informs (a diagonal entry above 1e-12 of the largest), every eigenvalue of the
// Jacobi-scaled Λ̃_II = S Λ_II S (S = diag(Λ_II)^(-1/2)) raised to at least
// `relative_floor` τ > 0; Λ's rows and columns outside I and g outside I set to zero, g
// on I kept (estimator/marginalization.h says why a floor; FloorScope::kAllDirections).
// That is S⁻¹ V diag(max(λ, τ)) Vᵀ S⁻¹ for Λ̃_II's whole decomposition, formed as
//   Λ_II + S⁻¹ V_l (τ − diag(λ_l)) V_lᵀ S⁻¹
// from the eigenpairs (λ_l, V_l) of Λ̃_II below τ only, and a Λ whose scaled Λ̃ − τI has
// a Cholesky factor returned as it is. Why not the whole decomposition: six n³ flops and
// more for a floor that moves a few directions; a device floors its condensed prior (up
// to 600 dimensions) inside its step (bench/RESULTS.md, "Right in 3D, fifth round").
// `constant` (optional): ½ g_Iᵀ Λ'_II⁻¹ g_I of the floored Λ', the constant c that makes
// its prior factor's minimum 0 (MarginalPriorCost; ½‖r₀‖² of a square root R, r₀ with
// RᵀR = Λ', Rᵀr₀ = g), from one Cholesky factor of the floored scaled block (every eigenvalue
// at least τ, so it has one). Why: MakeMarginalCost needs Λ', g and c, not R, and the
// device's dense summary prior on grid3d (1,800 dimensions) took 1.9-3 s for R's whole
// eigen-decomposition (bench/RESULTS.md, "Right in 3D, sixth round").
// False (and `floored`, `constant` untouched) when τ is not positive and finite, Λ is
// not square and finite, nothing is informed or the eigen-decomposition fails.
bool FloorMarginalOnAllDirections(const LinearizedMarginal& marginal, double relative_floor,
                                  LinearizedMarginal* floored, double* constant = nullptr);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_
