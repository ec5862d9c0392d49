#include "factors/linear_prior_cost.h"

#include <utility>

#include <glog/logging.h>

#include "factors/pose_manifolds.h"

namespace csslam {

LinearPriorCost::LinearPriorCost(std::vector<VariableType> block_types,
                                 Eigen::VectorXd linearization_point,
                                 Eigen::MatrixXd sqrt_information,
                                 Eigen::VectorXd residual_offset)
    : block_types_(std::move(block_types)),
      linearization_point_(std::move(linearization_point)),
      sqrt_information_(std::move(sqrt_information)),
      residual_offset_(std::move(residual_offset)) {
  CHECK(!block_types_.empty());
  int ambient = 0, tangent = 0;
  for (const VariableType type : block_types_) {
    ambient_offsets_.push_back(ambient);
    tangent_offsets_.push_back(tangent);
    ambient += AmbientSize(type);
    tangent += TangentSize(type);
    mutable_parameter_block_sizes()->push_back(AmbientSize(type));
  }
  CHECK_EQ(linearization_point_.size(), ambient);
  CHECK_EQ(sqrt_information_.cols(), tangent);
  CHECK_EQ(sqrt_information_.rows(), residual_offset_.size());
  CHECK_GT(residual_offset_.size(), 0);
  set_num_residuals(static_cast<int>(residual_offset_.size()));
}

bool LinearPriorCost::Evaluate(double const* const* parameters, double* residuals,
                               double** jacobians) const {
  const int num_blocks = static_cast<int>(block_types_.size());
  const int tangent_size = static_cast<int>(sqrt_information_.cols());
  Eigen::VectorXd delta(tangent_size);
  // Per block: the Jacobian of x ⊟ x̄ with respect to x (tangent x ambient).
  std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>
      minus_jacobians(num_blocks);
  for (int b = 0; b < num_blocks; ++b) {
    const VariableType type = block_types_[b];
    const bool want_jacobian = jacobians != nullptr && jacobians[b] != nullptr;
    if (want_jacobian) minus_jacobians[b].resize(TangentSize(type), AmbientSize(type));
    MinusWithJacobian(type, parameters[b],
                      linearization_point_.data() + ambient_offsets_[b],
                      delta.data() + tangent_offsets_[b],
                      want_jacobian ? minus_jacobians[b].data() : nullptr);
  }
  Eigen::Map<Eigen::VectorXd> r(residuals, num_residuals());
  r = sqrt_information_ * delta + residual_offset_;
  if (jacobians == nullptr) return true;
  for (int b = 0; b < num_blocks; ++b) {
    if (jacobians[b] == nullptr) continue;
    const VariableType type = block_types_[b];
    Eigen::Map<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> j(
        jacobians[b], num_residuals(), AmbientSize(type));
    j = sqrt_information_.middleCols(tangent_offsets_[b], TangentSize(type)) *
        minus_jacobians[b];
  }
  return true;
}

}  // namespace csslam
