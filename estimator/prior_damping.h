#ifndef CSSLAM_ESTIMATOR_PRIOR_DAMPING_H_
#define CSSLAM_ESTIMATOR_PRIOR_DAMPING_H_

#include "estimator/linearized_marginal.h"

namespace csslam {

// The marginal with its information lifted by μ I, μ = `relative` × the largest
// diagonal entry of Λ (g and x̄ unchanged): ½ δᵀ(Λ + μ I)δ + gᵀδ. Why: a summary's
// quadratic model of the history holds only near x̄, and its weakest directions (a
// whole boundary moving together, λ down to 1e-8 of the largest on parking-garage)
// let the device's solve slide far along them, to a minimum of the model that the
// exact history does not have (issue 21). μ bounds how far a force can push along
// them, and changes no gradient at x̄, so zero lag stays exact
// (docs/marginalization.md §1). `relative` <= 0, or an empty marginal: unchanged.
LinearizedMarginal DampedTowardPoint(const LinearizedMarginal& marginal, double relative);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_PRIOR_DAMPING_H_
