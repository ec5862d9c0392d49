#ifndef CSSLAM_ESTIMATOR_MARGINAL_PRIOR_COST_H_
#define CSSLAM_ESTIMATOR_MARGINAL_PRIOR_COST_H_

#include <mutex>

#include <ceres/cost_function.h>
#include <Eigen/Core>

#include "estimator/linearized_marginal.h"

namespace csslam {

// A LinearizedMarginal (Λ, g, x̄) as a factor of a GraphProblem: the cost
//   ½ δᵀΛδ + gᵀδ + c,   δ = x ⊟ x̄ (per block, each variable's manifold Minus),
// with c = ½ gᵀΛ⁺g >= 0, so that its minimum is 0 as a residual's is (the relative
// function tolerances of the solvers compare against the same cost as before). The
// marginal is the one representation the device holds of a prior: the window solver,
// the marginalizations (AddNormalEquations) and the device's core read it as it is.
// Λ must be positive semi-definite and g in its range (MakeMarginalCost's projection).
//
// As a ceres::CostFunction it is r = R δ + r₀ with RᵀR = Λ, Rᵀr₀ = g (n residuals,
// n the tangent dimension; zero rows for Λ's null directions), square-rooted on the
// first Evaluate only: Ceres needs it for the device's windows with landmarks (its
// Schur ordering eliminates them first), nothing else evaluates it.
class MarginalPriorCost : public ceres::CostFunction {
 public:
  // `constant`: c above (MakeMarginalCost gives ½‖r₀‖² of its square root).
  MarginalPriorCost(LinearizedMarginal marginal, double constant);

  const LinearizedMarginal& marginal() const { return marginal_; }
  double constant() const { return constant_; }

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  // R and r₀, once (thread-safe: Ceres may evaluate blocks in parallel).
  void SquareRoot() const;

  const LinearizedMarginal marginal_;
  const double constant_;
  mutable std::once_flag square_root_once_;
  mutable Eigen::MatrixXd sqrt_information_;
  mutable Eigen::VectorXd residual_offset_;
};

// The factor's marginal when `cost` is a MarginalPriorCost, else null.
const MarginalPriorCost* AsMarginalPrior(const ceres::CostFunction* cost);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_MARGINAL_PRIOR_COST_H_
