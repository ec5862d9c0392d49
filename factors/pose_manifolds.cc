#include "factors/pose_manifolds.h"

#include <ceres/jet.h>
#include <glog/logging.h>

namespace csslam {
namespace {

// Differentiates Manifold::Minus(y, x) with respect to y by forward-mode Jets.
template <typename Manifold, int kAmbient, int kTangent>
void MinusWithJacobianImpl(const double* y, const double* x, double* y_minus_x,
                           double* jacobian) {
  const Manifold manifold;
  if (jacobian == nullptr) {
    manifold.Minus(y, x, y_minus_x);
    return;
  }
  using Jet = ceres::Jet<double, kAmbient>;
  Jet y_jet[kAmbient], x_jet[kAmbient], out[kTangent];
  for (int i = 0; i < kAmbient; ++i) {
    y_jet[i] = Jet(y[i], i);
    x_jet[i] = Jet(x[i]);
  }
  manifold.Minus(y_jet, x_jet, out);
  for (int r = 0; r < kTangent; ++r) {
    y_minus_x[r] = out[r].a;
    for (int c = 0; c < kAmbient; ++c) jacobian[r * kAmbient + c] = out[r].v[c];
  }
}

// SE(2) for Ceres with its Jacobians written out: both are the identity (the angle's
// wrap has slope 1). Why not AutoDiffManifold: Ceres asks for PlusJacobian of every
// parameter block at every evaluation, and the Jets that compute this identity were 5%
// of a whole M3500 run (the server's and the pseudo ground truth's solves).
class Pose2CeresManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 3; }
  int TangentSize() const override { return 3; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    return Pose2Manifold().Plus(x, delta, x_plus_delta);
  }
  bool PlusJacobian(const double* /*x*/, double* jacobian) const override {
    Eigen::Map<Eigen::Matrix3d>(jacobian).setIdentity();
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    return Pose2Manifold().Minus(y, x, y_minus_x);
  }
  bool MinusJacobian(const double* /*x*/, double* jacobian) const override {
    Eigen::Map<Eigen::Matrix3d>(jacobian).setIdentity();
    return true;
  }
};

// SE(3) for Ceres with its Plus Jacobian written out: at δ = 0, ∂(Exp(w) q)/∂w =
// R(q) [½ I; 0] (R(q): the right quaternion product, coefficients (x, y, z, w)), and
// the translation's is I. Why not AutoDiffManifold: as for SE(2), Ceres and the window
// solver ask for it at every parameter block and linearization, and 6-dimensional Jets
// through the exponential cost several times this. Minus and its Jacobian (rarely
// asked for) keep the templated functor and its Jets.
class Pose3CeresManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    return Pose3Manifold().Plus(x, delta, x_plus_delta);
  }
  bool PlusJacobian(const double* x, double* jacobian) const override {
    Pose3PlusJacobian(x, jacobian);
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    return Pose3Manifold().Minus(y, x, y_minus_x);
  }
  bool MinusJacobian(const double* x, double* jacobian) const override {
    double zero[6];
    MinusWithJacobianImpl<Pose3Manifold, 7, 6>(x, x, zero, jacobian);
    return true;
  }
};

// SE(3)'s δ = y ⊟ x and ∂((y ⊞ ε) ⊟ x)/∂ε at ε = 0 in closed form. With D = q_y q̄_x
// (the shorter sign), φ = Log(D) and θ = |φ|, y ⊞ ε left-multiplies D by Exp(ε_r), so
// the rotation block is the inverse left Jacobian of SO(3),
//   J_l⁻¹(φ) = I − ½[φ]× + c [φ]×²,  c = (1 − (θ/2) cot(θ/2)) / θ²,
// with cot(θ/2) = D_w / |D_v| (no trigonometry; c = 1/π² at θ = π, where D_w = 0), its
// series 1/12 + θ²/720 + θ⁴/30240 below θ = 1e-2; the translation block is I. Why
// not Jets through Minus (as it was): every SE(3) prior piece of every whole-window
// solve asks for it at every linearization.
void Pose3MinusWithTangentJacobian(const double* y, const double* x, double* y_minus_x,
                                   double* jacobian) {
  Pose3Manifold().Minus(y, x, y_minus_x);
  if (jacobian == nullptr) return;
  const Eigen::Map<const Eigen::Quaterniond> qy(y + 3), qx(x + 3);
  Eigen::Quaterniond d = qy * qx.conjugate();
  if (d.w() < 0.0) d.coeffs() = -d.coeffs();
  const Eigen::Vector3d phi(y_minus_x[3], y_minus_x[4], y_minus_x[5]);
  const double theta_sq = phi.squaredNorm();
  double c;
  if (theta_sq < 1e-4) {
    c = 1.0 / 12.0 + theta_sq * (1.0 / 720.0 + theta_sq / 30240.0);
  } else {
    const double theta = std::sqrt(theta_sq);
    c = (1.0 - 0.5 * theta * d.w() / d.vec().norm()) / theta_sq;
  }
  Eigen::Matrix3d skew;
  skew << 0.0, -phi.z(), phi.y(),
          phi.z(), 0.0, -phi.x(),
          -phi.y(), phi.x(), 0.0;
  Eigen::Map<Eigen::Matrix<double, 6, 6, Eigen::RowMajor>> j(jacobian);
  j.setZero();
  j.topLeftCorner<3, 3>().setIdentity();
  j.bottomRightCorner<3, 3>() = Eigen::Matrix3d::Identity() - 0.5 * skew + c * skew * skew;
}

}  // namespace

void Pose3PlusJacobian(const double* x, double* jacobian) {
  Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> j(jacobian);
  const double qx = x[3], qy = x[4], qz = x[5], qw = x[6];
  j.setZero();
  j.topLeftCorner<3, 3>().setIdentity();
  // ½ of R(q)'s first three columns: rows x, y, z are ½ (q_w I − [q_v]×), row w −½ q_vᵀ.
  j.bottomRightCorner<4, 3>() << qw, qz, -qy,
                                 -qz, qw, qx,
                                 qy, -qx, qw,
                                 -qx, -qy, -qz;
  j.bottomRightCorner<4, 3>() *= 0.5;
}

std::unique_ptr<ceres::Manifold> MakeManifold(VariableType type) {
  switch (type) {
    case VariableType::kPose2:
      return std::make_unique<Pose2CeresManifold>();
    case VariableType::kPose3:
      return std::make_unique<Pose3CeresManifold>();
    case VariableType::kPoint3:
      return std::make_unique<ceres::EuclideanManifold<3>>();
  }
  LOG(FATAL) << "unknown variable type";
  return nullptr;
}

void MinusWithJacobian(VariableType type, const double* y, const double* x,
                       double* y_minus_x, double* jacobian) {
  switch (type) {
    case VariableType::kPose2:
      return MinusWithJacobianImpl<Pose2Manifold, 3, 3>(y, x, y_minus_x, jacobian);
    case VariableType::kPose3:
      return MinusWithJacobianImpl<Pose3Manifold, 7, 6>(y, x, y_minus_x, jacobian);
    case VariableType::kPoint3:
      for (int i = 0; i < 3; ++i) y_minus_x[i] = y[i] - x[i];
      if (jacobian != nullptr) Eigen::Map<Eigen::Matrix3d>(jacobian).setIdentity();
      return;
  }
  LOG(FATAL) << "unknown variable type";
}

void MinusWithTangentJacobian(VariableType type, const double* y, const double* x,
                              double* y_minus_x, double* jacobian) {
  switch (type) {
    case VariableType::kPose2:
      MinusWithJacobianImpl<Pose2Manifold, 3, 3>(y, x, y_minus_x, nullptr);
      if (jacobian != nullptr) Eigen::Map<Eigen::Matrix3d>(jacobian).setIdentity();
      return;
    case VariableType::kPose3:
      return Pose3MinusWithTangentJacobian(y, x, y_minus_x, jacobian);
    case VariableType::kPoint3:
      for (int i = 0; i < 3; ++i) y_minus_x[i] = y[i] - x[i];
      if (jacobian != nullptr) Eigen::Map<Eigen::Matrix3d>(jacobian).setIdentity();
      return;
  }
  LOG(FATAL) << "unknown variable type";
}

void ManifoldPlus(VariableType type, const double* x, const double* delta,
                  double* x_plus_delta) {
  switch (type) {
    case VariableType::kPose2:
      Pose2Manifold().Plus(x, delta, x_plus_delta);
      return;
    case VariableType::kPose3:
      Pose3Manifold().Plus(x, delta, x_plus_delta);
      return;
    case VariableType::kPoint3:
      for (int i = 0; i < 3; ++i) x_plus_delta[i] = x[i] + delta[i];
      return;
  }
  LOG(FATAL) << "unknown variable type";
}

}  // namespace csslam
