#ifndef CSSLAM_FACTORS_RELATIVE_POSE_ERROR_H_
#define CSSLAM_FACTORS_RELATIVE_POSE_ERROR_H_

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "factors/pose_math.h"
#include "factors/sqrt_information.h"

namespace csslam {

// SE(2) relative pose error between poses a = [t_a, θ_a] and b, measurement
// z = [t_ab, θ_ab] (b in a's frame):
//   e = [ R_aᵀ (t_b − t_a) − t_ab ;  wrap(θ_b − θ_a − θ_ab) ],  residual = U e,
// UᵀU = Ω. This is the error of Ceres' pose_graph_2d and of g2o's EDGE_SE2 cost.
class RelativePose2Error {
 public:
  RelativePose2Error(const Eigen::Vector3d& measurement,
                     const Eigen::Matrix3d& sqrt_information)
      : measurement_(measurement), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* a, const T* b, T* residual) const {
    const Eigen::Matrix<T, 3, 1> ab = BetweenPose2(a, b);
    Eigen::Matrix<T, 3, 1> e;
    e.template head<2>() = ab.template head<2>() - measurement_.head<2>().cast<T>();
    // ab[2] is wrapped already; wrap the difference again.
    e[2] = WrapAngle(T(ab[2] - T(measurement_[2])));
    Eigen::Map<Eigen::Matrix<T, 3, 1>> r(residual);
    r = sqrt_information_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::VectorXd& measurement,
                                     const Eigen::MatrixXd& information) {
    return new ceres::AutoDiffCostFunction<RelativePose2Error, 3, 3, 3>(
        new RelativePose2Error(measurement, SqrtInformation<3>(information)));
  }

 private:
  const Eigen::Vector3d measurement_;
  const Eigen::Matrix3d sqrt_information_;
};

// SE(3) relative pose error between a = [p_a, q_a] and b, measurement z = [p_ab, q_ab]:
//   e = [ R_aᵀ (p_b − p_a) − p_ab ;  2 vec(q_ab · (q_a⁻¹ q_b)⁻¹) ],  residual = U e,
// as in Ceres' pose_graph_3d, with Ω in g2o's (translation, rotation) order.
class RelativePose3Error {
 public:
  RelativePose3Error(const Eigen::Matrix<double, 7, 1>& measurement,
                     const Eigen::Matrix<double, 6, 6>& sqrt_information)
      : measurement_(measurement), sqrt_information_(sqrt_information) {}

  template <typename T>
  bool operator()(const T* a, const T* b, T* residual) const {
    const Eigen::Matrix<T, 7, 1> ab = BetweenPose3(a, b);
    const Eigen::Quaternion<T> q_ab_estimated(ab[6], ab[3], ab[4], ab[5]);
    const Eigen::Quaternion<T> q_ab_measured{T(measurement_[6]), T(measurement_[3]),
                                             T(measurement_[4]), T(measurement_[5])};
    const Eigen::Quaternion<T> delta_q = q_ab_measured * q_ab_estimated.conjugate();
    Eigen::Matrix<T, 6, 1> e;
    e.template head<3>() = ab.template head<3>() - measurement_.head<3>().cast<T>();
    e.template tail<3>() = T(2.0) * delta_q.vec();
    Eigen::Map<Eigen::Matrix<T, 6, 1>> r(residual);
    r = sqrt_information_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::VectorXd& measurement,
                                     const Eigen::MatrixXd& information) {
    return new ceres::AutoDiffCostFunction<RelativePose3Error, 6, 7, 7>(
        new RelativePose3Error(measurement, SqrtInformation<6>(information)));
  }

 private:
  const Eigen::Matrix<double, 7, 1> measurement_;
  const Eigen::Matrix<double, 6, 6> sqrt_information_;
};

}  // namespace csslam

#endif  // CSSLAM_FACTORS_RELATIVE_POSE_ERROR_H_
