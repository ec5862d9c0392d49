#ifndef CSSLAM_FACTORS_POSE_PRIOR_ERROR_H_
#define CSSLAM_FACTORS_POSE_PRIOR_ERROR_H_

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>

#include "factors/pose_manifolds.h"
#include "factors/sqrt_information.h"

namespace csslam {

// A prior on one pose x with mean x₀ and information Ω on the tangent space:
//   residual = U (x ⊟ x₀),  UᵀU = Ω,
// with ⊟ the manifold's Minus (factors/pose_manifolds.h), so Ω is in the tangent
// coordinates of the variable (e.g. a marginal covariance's inverse).
template <typename Manifold, int kAmbient, int kTangent>
class PosePriorError {
 public:
  PosePriorError(const Eigen::Matrix<double, kAmbient, 1>& prior,
                 const Eigen::Matrix<double, kTangent, kTangent>& sqrt_information)
      : prior_(prior), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* x, T* residual) const {
    const Eigen::Matrix<T, kAmbient, 1> prior = prior_.template cast<T>();
    Eigen::Matrix<T, kTangent, 1> e;
    Manifold().Minus(x, prior.data(), e.data());
    Eigen::Map<Eigen::Matrix<T, kTangent, 1>> r(residual);
    r = sqrt_information_.template cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::VectorXd& prior,
                                     const Eigen::MatrixXd& information) {
    return new ceres::AutoDiffCostFunction<PosePriorError, kTangent, kAmbient>(
        new PosePriorError(prior, SqrtInformation<kTangent>(information)));
  }

 private:
  const Eigen::Matrix<double, kAmbient, 1> prior_;
  const Eigen::Matrix<double, kTangent, kTangent> sqrt_information_;
};

using Pose2PriorError = PosePriorError<Pose2Manifold, 3, 3>;
using Pose3PriorError = PosePriorError<Pose3Manifold, 7, 6>;

}  // namespace csslam

#endif  // CSSLAM_FACTORS_POSE_PRIOR_ERROR_H_
