#ifndef CSSLAM_FACTORS_POSE_MATH_H_
#define CSSLAM_FACTORS_POSE_MATH_H_

// Pose algebra on ambient coordinates, templated on the scalar so that the same
// code serves plain doubles (datasets, generators) and Ceres Jets (factors).
//   SE(2): [x, y, theta]
//   SE(3): [x, y, z, qx, qy, qz, qw]  (Eigen's quaternion coefficient order)

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <ceres/jet.h>

namespace csslam {

// Wraps an angle to [-pi, pi).
template <typename T>
T WrapAngle(const T& angle) {
  using std::floor;
  const T two_pi(2.0 * M_PI);
  return angle - two_pi * floor((angle + T(M_PI)) / two_pi);
}

// a ⊕ b for SE(2).
template <typename T>
Eigen::Matrix<T, 3, 1> ComposePose2(const T* a, const T* b) {
  using std::cos;
  using std::sin;
  const T c = cos(a[2]), s = sin(a[2]);
  Eigen::Matrix<T, 3, 1> out;
  out << a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1],
      WrapAngle(T(a[2] + b[2]));
  return out;
}

// a⁻¹ ⊕ b for SE(2): the pose of b in a's frame.
template <typename T>
Eigen::Matrix<T, 3, 1> BetweenPose2(const T* a, const T* b) {
  using std::cos;
  using std::sin;
  const T c = cos(a[2]), s = sin(a[2]);
  const T dx = b[0] - a[0], dy = b[1] - a[1];
  Eigen::Matrix<T, 3, 1> out;
  out << c * dx + s * dy, -s * dx + c * dy, WrapAngle(T(b[2] - a[2]));
  return out;
}

// a ⊕ b for SE(3).
template <typename T>
Eigen::Matrix<T, 7, 1> ComposePose3(const T* a, const T* b) {
  Eigen::Map<const Eigen::Matrix<T, 3, 1>> pa(a), pb(b);
  Eigen::Map<const Eigen::Quaternion<T>> qa(a + 3), qb(b + 3);
  Eigen::Matrix<T, 7, 1> out;
  out.template head<3>() = pa + qa * pb;
  out.template tail<4>() = (qa * qb).coeffs();
  return out;
}

// a⁻¹ ⊕ b for SE(3).
template <typename T>
Eigen::Matrix<T, 7, 1> BetweenPose3(const T* a, const T* b) {
  Eigen::Map<const Eigen::Matrix<T, 3, 1>> pa(a), pb(b);
  Eigen::Map<const Eigen::Quaternion<T>> qa(a + 3), qb(b + 3);
  const Eigen::Quaternion<T> qa_inv = qa.conjugate();
  Eigen::Matrix<T, 7, 1> out;
  out.template head<3>() = qa_inv * (pb - pa);
  out.template tail<4>() = (qa_inv * qb).coeffs();
  return out;
}

}  // namespace csslam

#endif  // CSSLAM_FACTORS_POSE_MATH_H_
