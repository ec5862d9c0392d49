#ifndef CSSLAM_FACTORS_LINEAR_PRIOR_COST_H_
#define CSSLAM_FACTORS_LINEAR_PRIOR_COST_H_

#include <vector>

#include <ceres/cost_function.h>
#include <Eigen/Core>

#include "factors/variable_type.h"

namespace csslam {

// The dense linear prior of a marginal over any set of variable blocks:
//   r = R · (x ⊟ x̄) + r₀,
// where x̄ is the linearization point, ⊟ each block's manifold Minus (so x ⊟ x̄ are
// the same tangent coordinates in which the marginal's Jacobians were taken), and
// RᵀR = Λ, Rᵀr₀ = g for a marginal with information Λ and gradient g: then
//   ½‖r‖² = ½ δᵀΛδ + gᵀδ + const,  δ = x ⊟ x̄.
// R may have fewer rows than the tangent dimension (rank-deficient Λ). Jacobians are
// exact: Minus is differentiated at x, not only at x = x̄.
class LinearPriorCost : public ceres::CostFunction {
 public:
  // `linearization_point` concatenates the blocks' ambient vectors; R has as many
  // columns as the blocks' tangent sizes add up to; r₀ has R's row count.
  LinearPriorCost(std::vector<VariableType> block_types,
                  Eigen::VectorXd linearization_point, Eigen::MatrixXd sqrt_information,
                  Eigen::VectorXd residual_offset);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const std::vector<VariableType> block_types_;
  std::vector<int> ambient_offsets_;
  std::vector<int> tangent_offsets_;
  const Eigen::VectorXd linearization_point_;
  const Eigen::MatrixXd sqrt_information_;
  const Eigen::VectorXd residual_offset_;
};

}  // namespace csslam

#endif  // CSSLAM_FACTORS_LINEAR_PRIOR_COST_H_
