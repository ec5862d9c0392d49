#include "estimator/marginal_prior_cost.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <glog/logging.h>

#include "factors/pose_manifolds.h"

namespace csslam {

MarginalPriorCost::MarginalPriorCost(LinearizedMarginal marginal, double constant)
    : marginal_(std::move(marginal)), constant_(constant) {
  CHECK(!marginal_.empty());
  CHECK_EQ(marginal_.keys.size(), marginal_.types.size());
  int ambient = 0;
  for (const VariableType type : marginal_.types) {
    ambient += AmbientSize(type);
    mutable_parameter_block_sizes()->push_back(AmbientSize(type));
  }
  const int n = marginal_.TangentDimension();
  CHECK_EQ(marginal_.linearization_point.size(), ambient);
  CHECK_EQ(marginal_.information.rows(), n);
  CHECK_EQ(marginal_.information.cols(), n);
  CHECK(std::isfinite(constant_) && constant_ >= 0.0) << "constant " << constant_;
  set_num_residuals(n);
}

void MarginalPriorCost::SquareRoot() const {
  const int n = marginal_.TangentDimension();
  // Cholesky when Λ is positive definite (R = Lᵀ, r₀ = L⁻¹g); else the
  // eigen-decomposition, R = diag(√λ)Vᵀ and r₀ = diag(λ^(-1/2))Vᵀg on λ > 0 (g lies in
  // Λ's range), zero rows on the rest.
  const Eigen::LLT<Eigen::MatrixXd> llt(marginal_.information);
  if (llt.info() == Eigen::Success) {
    sqrt_information_ = llt.matrixU();
    residual_offset_ = llt.matrixL().solve(marginal_.gradient);
    return;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eigen(marginal_.information);
  const Eigen::VectorXd& values = eigen.eigenvalues();
  const double cut = 1e-14 * std::max(values.cwiseAbs().maxCoeff(), 1e-300);
  sqrt_information_.setZero(n, n);
  residual_offset_.setZero(n);
  for (int k = 0; k < n; ++k) {
    if (values[k] <= cut) continue;
    const double s = std::sqrt(values[k]);
    sqrt_information_.row(k) = s * eigen.eigenvectors().col(k).transpose();
    residual_offset_[k] = eigen.eigenvectors().col(k).dot(marginal_.gradient) / s;
  }
}

bool MarginalPriorCost::Evaluate(double const* const* parameters, double* residuals,
                                 double** jacobians) const {
  std::call_once(square_root_once_, [this] { SquareRoot(); });
  const int num_blocks = static_cast<int>(marginal_.types.size());
  Eigen::VectorXd delta(marginal_.TangentDimension());
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // Per block: the Jacobian of x ⊟ x̄ with respect to x (tangent x ambient).
  std::vector<RowMatrix> minus_jacobians(num_blocks);
  std::vector<int> tangent_offsets(num_blocks);
  for (int b = 0, a = 0, t = 0; b < num_blocks; ++b) {
    const VariableType type = marginal_.types[b];
    const bool want_jacobian = jacobians != nullptr && jacobians[b] != nullptr;
    if (want_jacobian) minus_jacobians[b].resize(TangentSize(type), AmbientSize(type));
    MinusWithJacobian(type, parameters[b], marginal_.linearization_point.data() + a,
                      delta.data() + t, want_jacobian ? minus_jacobians[b].data() : nullptr);
    tangent_offsets[b] = t;
    a += AmbientSize(type);
    t += TangentSize(type);
  }
  Eigen::Map<Eigen::VectorXd> r(residuals, num_residuals());
  r = sqrt_information_ * delta + residual_offset_;
  if (jacobians == nullptr) return true;
  for (int b = 0; b < num_blocks; ++b) {
    if (jacobians[b] == nullptr) continue;
    const VariableType type = marginal_.types[b];
    Eigen::Map<RowMatrix> j(jacobians[b], num_residuals(), AmbientSize(type));
    j = sqrt_information_.middleCols(tangent_offsets[b], TangentSize(type)) *
        minus_jacobians[b];
  }
  return true;
}

const MarginalPriorCost* AsMarginalPrior(const ceres::CostFunction* cost) {
  return dynamic_cast<const MarginalPriorCost*>(cost);
}

}  // namespace csslam
