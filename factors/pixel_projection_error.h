#ifndef CSSLAM_FACTORS_PIXEL_PROJECTION_ERROR_H_
#define CSSLAM_FACTORS_PIXEL_PROJECTION_ERROR_H_

#include <ceres/autodiff_cost_function.h>
#include <Eigen/Core>

#include "factors/point_observation_error.h"
#include "factors/sqrt_information.h"

namespace csslam {

// A pinhole camera with known intrinsics K = [fx, fy, cx, cy] at sensor offset S of
// pose a, observing landmark p at pixel z = (u, v); the camera looks along +z:
//   [x, y, d] = p_s(a, p),  π = [fx x/d + cx, fy y/d + cy],  e = π − z,  residual = U e.
// A point at depth d <= min_depth (behind or on the camera plane) has no projection:
// the evaluation fails, so Ceres rejects a step that puts it there.
class PixelProjectionError {
 public:
  static constexpr double kMinDepth = 1e-6;

  PixelProjectionError(const Eigen::Vector2d& measurement,
                       const Eigen::Matrix2d& sqrt_information,
                       const Eigen::Matrix<double, 7, 1>& sensor,
                       const Eigen::Vector4d& intrinsics)
      : measurement_(measurement),
        sqrt_information_(sqrt_information),
        sensor_(sensor),
        intrinsics_(intrinsics) {}

  template <typename T>
  bool operator()(const T* pose, const T* point, T* residual) const {
    const Eigen::Matrix<T, 3, 1> c = PointInSensor(pose, point, sensor_);
    if (!(c[2] > T(kMinDepth))) return false;
    Eigen::Matrix<T, 2, 1> e;
    e[0] = T(intrinsics_[0]) * c[0] / c[2] + T(intrinsics_[2]) - T(measurement_[0]);
    e[1] = T(intrinsics_[1]) * c[1] / c[2] + T(intrinsics_[3]) - T(measurement_[1]);
    Eigen::Map<Eigen::Matrix<T, 2, 1>> r(residual);
    r = sqrt_information_.cast<T>() * e;
    return true;
  }

  static ceres::CostFunction* Create(const Eigen::VectorXd& measurement,
                                     const Eigen::MatrixXd& information,
                                     const Eigen::Matrix<double, 7, 1>& sensor,
                                     const Eigen::Vector4d& intrinsics) {
    return new ceres::AutoDiffCostFunction<PixelProjectionError, 2, 7, 3>(
        new PixelProjectionError(measurement, SqrtInformation<2>(information), sensor,
                                 intrinsics));
  }

 private:
  const Eigen::Vector2d measurement_;
  const Eigen::Matrix2d sqrt_information_;
  const Eigen::Matrix<double, 7, 1> sensor_;
  const Eigen::Vector4d intrinsics_;
};

}  // namespace csslam

#endif  // CSSLAM_FACTORS_PIXEL_PROJECTION_ERROR_H_
