#ifndef CSSLAM_TEST_NUMERIC_JACOBIAN_H_
#define CSSLAM_TEST_NUMERIC_JACOBIAN_H_

// An independent check of a cost function's Jacobians in tangent coordinates:
// central differences of r(x_b ⊞ ±h e_i), against the cost's own ambient Jacobian
// times the manifold's PlusJacobian.

#include <memory>
#include <string>
#include <vector>

#include <ceres/cost_function.h>
#include <Eigen/Core>

#include "factors/pose_manifolds.h"

namespace csslam {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

// Largest absolute difference between analytic and numeric tangent Jacobians, scaled
// by max(1, |J|).
inline double MaxTangentJacobianError(const ceres::CostFunction& cost,
                                      const std::vector<VariableType>& types,
                                      const std::vector<Eigen::VectorXd>& values,
                                      double step = 1e-6) {
  const int m = cost.num_residuals();
  const size_t num_blocks = values.size();
  std::vector<const double*> parameters;
  std::vector<RowMatrix> ambient(num_blocks);
  std::vector<double*> jacobians;
  for (size_t b = 0; b < num_blocks; ++b) {
    parameters.push_back(values[b].data());
    ambient[b].resize(m, values[b].size());
    jacobians.push_back(ambient[b].data());
  }
  Eigen::VectorXd r(m);
  if (!cost.Evaluate(parameters.data(), r.data(), jacobians.data())) return 1e300;
  double worst = 0.0;
  for (size_t b = 0; b < num_blocks; ++b) {
    const std::unique_ptr<ceres::Manifold> manifold = MakeManifold(types[b]);
    RowMatrix plus_jacobian(manifold->AmbientSize(), manifold->TangentSize());
    manifold->PlusJacobian(values[b].data(), plus_jacobian.data());
    const RowMatrix analytic = ambient[b] * plus_jacobian;
    for (int i = 0; i < manifold->TangentSize(); ++i) {
      Eigen::VectorXd delta = Eigen::VectorXd::Zero(manifold->TangentSize());
      Eigen::VectorXd xp(values[b].size()), xm(values[b].size());
      delta[i] = step;
      manifold->Plus(values[b].data(), delta.data(), xp.data());
      delta[i] = -step;
      manifold->Plus(values[b].data(), delta.data(), xm.data());
      Eigen::VectorXd rp(m), rm(m);
      std::vector<const double*> pp = parameters, pm = parameters;
      pp[b] = xp.data();
      pm[b] = xm.data();
      cost.Evaluate(pp.data(), rp.data(), nullptr);
      cost.Evaluate(pm.data(), rm.data(), nullptr);
      const Eigen::VectorXd numeric = (rp - rm) / (2.0 * step);
      const double scale = std::max(1.0, analytic.col(i).cwiseAbs().maxCoeff());
      worst = std::max(worst, (numeric - analytic.col(i)).cwiseAbs().maxCoeff() / scale);
    }
  }
  return worst;
}

}  // namespace csslam

#endif  // CSSLAM_TEST_NUMERIC_JACOBIAN_H_
