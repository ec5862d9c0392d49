#ifndef CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_
#define CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_

#include "estimator/linearized_marginal.h"

namespace csslam {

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
// False (and `floored` untouched) when τ is not positive and finite, Λ is not square
// and finite, nothing is informed or the eigen-decomposition fails.
bool FloorMarginalOnAllDirections(const LinearizedMarginal& marginal, double relative_floor,
                                  LinearizedMarginal* floored);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_EIGENVALUE_FLOOR_H_
