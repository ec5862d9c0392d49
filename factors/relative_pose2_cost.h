#ifndef CSSLAM_FACTORS_RELATIVE_POSE2_COST_H_
#define CSSLAM_FACTORS_RELATIVE_POSE2_COST_H_

#include <ceres/sized_cost_function.h>
#include <Eigen/Core>

namespace csslam {

// RelativePose2Error (factors/relative_pose_error.h) with its Jacobians written out:
//   e = [ R_aᵀ (t_b − t_a) − t_ab ;  wrap(θ_b − θ_a − θ_ab) ],  r = U e,
//   ∂e/∂t_a = −R_aᵀ,  ∂e/∂θ_a = [ y ; −x ; −1 ],  ∂e/∂t_b = R_aᵀ,  ∂e/∂θ_b = [ 0 ; 0 ; 1 ],
// with [x, y] = R_aᵀ (t_b − t_a) (the wrap's derivative is 1 almost everywhere).
// Why not AutoDiffCostFunction: the device linearizes every edge of its window in
// every iteration, and dual numbers through sin, cos and the wrap cost several times
// these few products. The functor stays as the reference that tests compare against.
class RelativePose2Cost final : public ceres::SizedCostFunction<3, 3, 3> {
 public:
  RelativePose2Cost(const Eigen::Vector3d& measurement, const Eigen::Matrix3d& sqrt_information)
      : measurement_(measurement), sqrt_information_(sqrt_information) {}

  static ceres::CostFunction* Create(const Eigen::VectorXd& measurement,
                                     const Eigen::MatrixXd& information);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

 private:
  const Eigen::Vector3d measurement_;
  const Eigen::Matrix3d sqrt_information_;
};

}  // namespace csslam

#endif  // CSSLAM_FACTORS_RELATIVE_POSE2_COST_H_
