#ifndef CSSLAM_FACTORS_POINT_OBSERVATION_ERROR_H_
#define CSSLAM_FACTORS_POINT_OBSERVATION_ERROR_H_

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "factors/pose_math.h"
#include "factors/sqrt_information.h"

namespace csslam {

// A landmark p (world frame) in the sensor frame of pose a = [t_a, q_a], whose sensor
// sits at S = [t_S, q_S] in the body frame:
//   p_s(a, p) = R_Sᵀ (R_aᵀ (p − t_a) − t_S).
// Templated on the scalar so that the point and pixel errors share it.
template <typename T>
Eigen::Matrix<T, 3, 1> PointInSensor(const T* a, const T* p,
                                     const Eigen::Matrix<double, 7, 1>& sensor) {
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> t_a(a);
  const Eigen::Quaternion<T> q_a(a[6], a[3], a[4], a[5]);
  const Eigen::Map<const Eigen::Matrix<T, 3, 1>> point(p);
  const Eigen::Quaternion<double> q_s(sensor[6], sensor[3], sensor[4], sensor[5]);
  const Eigen::Matrix<T, 3, 1> in_body = q_a.conjugate() * (point - t_a);
  return q_s.conjugate().cast<T>() * (in_body - sensor.head<3>().cast<T>());
}

// g2o's EDGE_SE3_TRACKXYZ: measurement z = the landmark in the sensor frame,
//   e = p_s(a, p) − z,  residual = U e,  UᵀU = Ω (3x3).
class PointObservationError {
 public:
  PointObservationError(const Eigen::Vector3d& measurement,
                        const Eigen::Matrix3d& sqrt_information,
                        const Eigen::Matrix<double, 7, 1>& sensor)
      : measurement_(measurement), sqrt_information_(sqrt_information), sensor_(sensor) {}

  template <typename T>
  bool operator()(const T* pose, const T* point, T* residual) const {
    const Eigen::Matrix<T, 3, 1> e = PointInSensor(pose, point, sensor_) -
                                     measurement_.cast<T>();
    Eigen::Map<Eigen::Matrix<T, 3, 1>> r(residual);
    r = sqrt_information_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::VectorXd& measurement,
                                     const Eigen::MatrixXd& information,
                                     const Eigen::Matrix<double, 7, 1>& sensor) {
    return new ceres::AutoDiffCostFunction<PointObservationError, 3, 7, 3>(
        new PointObservationError(measurement, SqrtInformation<3>(information), sensor));
  }

 private:
  const Eigen::Vector3d measurement_;
  const Eigen::Matrix3d sqrt_information_;
  const Eigen::Matrix<double, 7, 1> sensor_;
};

}  // namespace csslam

#endif  // CSSLAM_FACTORS_POINT_OBSERVATION_ERROR_H_
