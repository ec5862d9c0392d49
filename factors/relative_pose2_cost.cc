#include "factors/relative_pose2_cost.h"

#include <cmath>

#include "factors/pose_math.h"
#include "factors/sqrt_information.h"

namespace csslam {

ceres::CostFunction* RelativePose2Cost::Create(const Eigen::VectorXd& measurement,
                                               const Eigen::MatrixXd& information) {
  return new RelativePose2Cost(measurement, SqrtInformation<3>(information));
}

bool RelativePose2Cost::Evaluate(double const* const* parameters, double* residuals,
                                 double** jacobians) const {
  const double* a = parameters[0];
  const double* b = parameters[1];
  const double c = std::cos(a[2]), s = std::sin(a[2]);
  const double dx = b[0] - a[0], dy = b[1] - a[1];
  const double x = c * dx + s * dy, y = -s * dx + c * dy;
  // The same wraps as RelativePose2Error.
  const Eigen::Vector3d e(x - measurement_[0], y - measurement_[1],
                          WrapAngle(WrapAngle(b[2] - a[2]) - measurement_[2]));
  Eigen::Map<Eigen::Vector3d> r(residuals);
  r = sqrt_information_ * e;
  if (jacobians == nullptr) return true;
  using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  if (jacobians[0] != nullptr) {
    RowMatrix3 de;
    de << -c, -s, y,
          s, -c, -x,
          0.0, 0.0, -1.0;
    Eigen::Map<RowMatrix3> j(jacobians[0]);
    j = sqrt_information_ * de;
  }
  if (jacobians[1] != nullptr) {
    RowMatrix3 de;
    de << c, s, 0.0,
          -s, c, 0.0,
          0.0, 0.0, 1.0;
    Eigen::Map<RowMatrix3> j(jacobians[1]);
    j = sqrt_information_ * de;
  }
  return true;
}

}  // namespace csslam
