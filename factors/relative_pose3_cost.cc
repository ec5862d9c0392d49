#include "factors/relative_pose3_cost.h"

#include <Eigen/Geometry>

#include "factors/relative_pose_error.h"
#include "factors/sqrt_information.h"

namespace csslam {
namespace {

using Matrix3 = Eigen::Matrix3d;

Matrix3 Skew(const Eigen::Vector3d& v) {
  Matrix3 s;
  s << 0.0, -v.z(), v.y(),
       v.z(), 0.0, -v.x(),
       -v.y(), v.x(), 0.0;
  return s;
}

// The vector rows of L(p), p ⊗ q = L(p) q, in (x, y, z, w) order: [p_w I + [p_v]×, p_v].
Eigen::Matrix<double, 3, 4> LeftVectorRows(const Eigen::Quaterniond& p) {
  Eigen::Matrix<double, 3, 4> l;
  l.leftCols<3>() = p.w() * Matrix3::Identity() + Skew(p.vec());
  l.col(3) = p.vec();
  return l;
}

// R(q), p ⊗ q = R(q) p, in (x, y, z, w) order.
Eigen::Matrix4d Right(const Eigen::Quaterniond& q) {
  Eigen::Matrix4d r;
  r.topLeftCorner<3, 3>() = q.w() * Matrix3::Identity() - Skew(q.vec());
  r.topRightCorner<3, 1>() = q.vec();
  r.bottomLeftCorner<1, 3>() = -q.vec().transpose();
  r(3, 3) = q.w();
  return r;
}

}  // namespace

ceres::CostFunction* RelativePose3Cost::Create(const Eigen::VectorXd& measurement,
                                               const Eigen::MatrixXd& information) {
  return new RelativePose3Cost(measurement, SqrtInformation<6>(information));
}

bool RelativePose3Cost::Evaluate(double const* const* parameters, double* residuals,
                                 double** jacobians) const {
  const double* a = parameters[0];
  const double* b = parameters[1];
  if (!RelativePose3Error(measurement_, sqrt_information_)(a, b, residuals)) return false;
  if (jacobians == nullptr || (jacobians[0] == nullptr && jacobians[1] == nullptr)) {
    return true;
  }
  const Eigen::Map<const Eigen::Vector3d> pa(a), pb(b);
  const Eigen::Map<const Eigen::Quaterniond> qa(a + 3), qb(b + 3);
  const Eigen::Quaterniond qm(measurement_[6], measurement_[3], measurement_[4],
                              measurement_[5]);
  const Eigen::Vector3d d = pb - pa;
  // M(q) v = v − 2w (u × v) + 2 u × (u × v) with u, w the vector and scalar parts of q_a.
  const Eigen::Vector3d u = qa.vec();
  const double w = qa.w();
  const Matrix3 m = Matrix3::Identity() - 2.0 * w * Skew(u) + 2.0 * Skew(u) * Skew(u);
  using RowMatrix67 = Eigen::Matrix<double, 6, 7, Eigen::RowMajor>;
  if (jacobians[0] != nullptr) {
    RowMatrix67 de = RowMatrix67::Zero();
    de.block<3, 3>(0, 0) = -m;
    // ∂(M(q) d)/∂u = 2w [d]× + 2 (u dᵀ + (u·d) I − 2 d uᵀ), ∂/∂w = −2 u × d.
    de.block<3, 3>(0, 3) =
        2.0 * w * Skew(d) + 2.0 * (u * d.transpose() + u.dot(d) * Matrix3::Identity() -
                                   2.0 * d * u.transpose());
    de.block<3, 1>(0, 6) = -2.0 * u.cross(d);
    de.block<3, 4>(3, 3) = 2.0 * LeftVectorRows(qm * qb.conjugate());
    Eigen::Map<RowMatrix67> j(jacobians[0]);
    j.noalias() = sqrt_information_ * de;
  }
  if (jacobians[1] != nullptr) {
    RowMatrix67 de = RowMatrix67::Zero();
    de.block<3, 3>(0, 0) = m;
    // D = L(q_m) R(q_a) q̄_b, and q̄_b = diag(−1, −1, −1, 1) q_b.
    Eigen::Matrix<double, 3, 4> rows = 2.0 * LeftVectorRows(qm) * Right(qa);
    rows.leftCols<3>() = -rows.leftCols<3>();
    de.block<3, 4>(3, 3) = rows;
    Eigen::Map<RowMatrix67> j(jacobians[1]);
    j.noalias() = sqrt_information_ * de;
  }
  return true;
}

bool RelativePose3Cost::EvaluateTangent(const double* a, const double* b,
                                        double* residuals, double* jacobian_a,
                                        double* jacobian_b) const {
  if (!RelativePose3Error(measurement_, sqrt_information_)(a, b, residuals)) return false;
  if (jacobian_a == nullptr && jacobian_b == nullptr) return true;
  const Eigen::Map<const Eigen::Vector3d> pa(a), pb(b);
  const Eigen::Map<const Eigen::Quaterniond> qa(a + 3), qb(b + 3);
  const Eigen::Quaterniond qm(measurement_[6], measurement_[3], measurement_[4],
                              measurement_[5]);
  const Matrix3 rt = qa.conjugate().toRotationMatrix();  // R_aᵀ
  const Eigen::Quaterniond dq = qm * qb.conjugate() * qa;
  const Matrix3 v = (dq.w() * Matrix3::Identity() + Skew(dq.vec())) * rt;
  // U's translation and rotation columns times the blocks above.
  const Eigen::Matrix<double, 6, 3> ut = sqrt_information_.leftCols<3>() * rt;
  const Eigen::Matrix<double, 6, 3> ur = sqrt_information_.rightCols<3>() * v;
  using RowMatrix6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
  if (jacobian_a != nullptr) {
    Eigen::Map<RowMatrix6> j(jacobian_a);
    j.leftCols<3>() = -ut;
    j.rightCols<3>().noalias() = ut * Skew(pb - pa);
    j.rightCols<3>() += ur;
  }
  if (jacobian_b != nullptr) {
    Eigen::Map<RowMatrix6> j(jacobian_b);
    j.leftCols<3>() = ut;
    j.rightCols<3>() = -ur;
  }
  return true;
}

}  // namespace csslam
