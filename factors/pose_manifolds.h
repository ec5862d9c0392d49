#ifndef CSSLAM_FACTORS_POSE_MANIFOLDS_H_
#define CSSLAM_FACTORS_POSE_MANIFOLDS_H_

// The manifolds of csslam's variables (see factors/variable_type.h for their
// coordinates). The Plus/Minus functors are templated so that Ceres' AutoDiffManifold
// can differentiate them, and so that the dense linear prior can differentiate Minus
// away from the linearization point (Ceres' MinusJacobian is only defined at y = x).

#include <cmath>
#include <memory>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <ceres/manifold.h>

#include "factors/pose_math.h"
#include "factors/variable_type.h"

namespace csslam {

// SE(2) as R² × SO(2): translation added, angle added and wrapped.
struct Pose2Manifold {
  template <typename T>
  bool Plus(const T* x, const T* delta, T* x_plus_delta) const {
    x_plus_delta[0] = x[0] + delta[0];
    x_plus_delta[1] = x[1] + delta[1];
    x_plus_delta[2] = WrapAngle(T(x[2] + delta[2]));
    return true;
  }
  template <typename T>
  bool Minus(const T* y, const T* x, T* y_minus_x) const {
    y_minus_x[0] = y[0] - x[0];
    y_minus_x[1] = y[1] - x[1];
    y_minus_x[2] = WrapAngle(T(y[2] - x[2]));
    return true;
  }
};

// SE(3) as R³ × SO(3) with a left-multiplied rotation-vector update. Minus takes the
// shorter of q and -q, so it does not care which sign of a quaternion is stored.
struct Pose3Manifold {
  template <typename T>
  bool Plus(const T* x, const T* delta, T* x_plus_delta) const {
    using std::cos;
    using std::sin;
    using std::sqrt;
    for (int i = 0; i < 3; ++i) x_plus_delta[i] = x[i] + delta[i];
    const T* w = delta + 3;
    const T angle_sq = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    Eigen::Quaternion<T> dq;
    // Below the threshold use the first-order expansion, whose derivative at zero is
    // exact (the closed form's sqrt has no derivative there).
    if (angle_sq > T(kSmallAngleSq)) {
      const T angle = sqrt(angle_sq);
      const T k = sin(angle / T(2.0)) / angle;
      dq = Eigen::Quaternion<T>(cos(angle / T(2.0)), k * w[0], k * w[1], k * w[2]);
    } else {
      dq = Eigen::Quaternion<T>(T(1.0), w[0] / T(2.0), w[1] / T(2.0), w[2] / T(2.0));
      dq.normalize();
    }
    Eigen::Map<const Eigen::Quaternion<T>> q(x + 3);
    Eigen::Map<Eigen::Quaternion<T>> q_out(x_plus_delta + 3);
    q_out = dq * q;
    return true;
  }

  template <typename T>
  bool Minus(const T* y, const T* x, T* y_minus_x) const {
    using std::atan2;
    using std::sqrt;
    for (int i = 0; i < 3; ++i) y_minus_x[i] = y[i] - x[i];
    Eigen::Map<const Eigen::Quaternion<T>> qy(y + 3), qx(x + 3);
    Eigen::Quaternion<T> d = qy * qx.conjugate();
    if (d.w() < T(0.0)) d.coeffs() = -d.coeffs();
    const T n_sq = d.vec().squaredNorm();
    // angle = 2 atan2(|v|, w); w = angle * v / |v|, which tends to 2 v / w.
    T scale;
    if (n_sq > T(kSmallAngleSq)) {
      const T n = sqrt(n_sq);
      scale = T(2.0) * atan2(n, d.w()) / n;
    } else {
      scale = T(2.0) / d.w();
    }
    for (int i = 0; i < 3; ++i) y_minus_x[3 + i] = scale * d.vec()[i];
    return true;
  }

  static constexpr double kSmallAngleSq = 1e-20;
};

// A new manifold object for `type` (the caller or a ceres::Problem owns it).
std::unique_ptr<ceres::Manifold> MakeManifold(VariableType type);

// Minus(y, x) and its Jacobian with respect to y (tangent x ambient, row-major), at
// any y. `jacobian` may be null.
void MinusWithJacobian(VariableType type, const double* y, const double* x,
                       double* y_minus_x, double* jacobian);
// δ = (y ⊞ ε) ⊟ x at ε = 0, i.e. y ⊟ x, and its Jacobian with respect to ε there
// (tangent × tangent, row-major; may be null): how a quadratic in δ = · ⊟ x reads in
// the tangent coordinates at y (the identity for SE(2) and points; for SE(3)
// diag(I₃, J_l⁻¹(Log(q_y q_x⁻¹))), not I once y has left x).
void MinusWithTangentJacobian(VariableType type, const double* y, const double* x,
                              double* y_minus_x, double* jacobian);
// True when the type's Plus Jacobian is the identity (SE(2): x + δ with the angle
// wrapped; points): linearizations skip its autodiff, most of a pose-graph factor's cost.
inline bool PlusJacobianIsIdentity(VariableType type) {
  return type == VariableType::kPose2 || type == VariableType::kPoint3;
}
// The SE(3) Plus Jacobian at x (7 x 6, row-major), ∂(x ⊞ δ)/∂δ at δ = 0.
void Pose3PlusJacobian(const double* x, double* jacobian);
// y ⊞ delta.
void ManifoldPlus(VariableType type, const double* x, const double* delta,
                  double* x_plus_delta);

}  // namespace csslam

#endif  // CSSLAM_FACTORS_POSE_MANIFOLDS_H_
