#ifndef CSSLAM_TEST_RANDOM_POSE_H_
#define CSSLAM_TEST_RANDOM_POSE_H_

#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "factors/variable_type.h"

namespace csslam {

// A random pose of `type`: translation uniform in [-scale, scale]³ (or ²), SE(2) angle
// uniform in (-2.5, 2.5), SE(3) rotation a normalized uniform quaternion.
inline Eigen::VectorXd RandomPose(VariableType type, std::mt19937* rng,
                                  double scale = 3.0) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::VectorXd p(AmbientSize(type));
  if (type == VariableType::kPose2) {
    p << scale * u(*rng), scale * u(*rng), 2.5 * u(*rng);
  } else {
    Eigen::Quaterniond q(u(*rng), u(*rng), u(*rng), u(*rng));
    q.normalize();
    p << scale * u(*rng), scale * u(*rng), scale * u(*rng), q.x(), q.y(), q.z(), q.w();
  }
  return p;
}

}  // namespace csslam

#endif  // CSSLAM_TEST_RANDOM_POSE_H_
