#ifndef CSSLAM_FACTORS_SQRT_INFORMATION_H_
#define CSSLAM_FACTORS_SQRT_INFORMATION_H_

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <glog/logging.h>

namespace csslam {

// U with UᵀU = Ω, the upper Cholesky factor: then ½‖U e‖² = ½ eᵀΩe. (The lower factor
// L of Ω = LLᵀ is not such a root: LᵀL ≠ Ω once Ω has off-diagonal terms.)
template <int N>
Eigen::Matrix<double, N, N> SqrtInformation(const Eigen::MatrixXd& information) {
  CHECK_EQ(information.rows(), N);
  CHECK_EQ(information.cols(), N);
  const Eigen::Matrix<double, N, N> omega = information;
  Eigen::LLT<Eigen::Matrix<double, N, N>> llt(omega);
  CHECK(llt.info() == Eigen::Success) << "information matrix is not positive definite";
  return llt.matrixU();
}

}  // namespace csslam

#endif  // CSSLAM_FACTORS_SQRT_INFORMATION_H_
