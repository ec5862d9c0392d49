#ifndef CSSLAM_ESTIMATOR_LINEAR_DENSE_CHOLESKY_H_
#define CSSLAM_ESTIMATOR_LINEAR_DENSE_CHOLESKY_H_

#include <Eigen/Core>

namespace csslam {

// The Cholesky factor L of a dense symmetric positive-definite matrix, formed in place
// in its lower triangle (the only part read), by LAPACK's dpotrf when csslam is built
// with CSSLAM_LAPACK (the default), else by Eigen's LLT. Why LAPACK: with
// OpenBLAS (scripts/setup.sh) its blocked kernels pick the CPU's vector units at run
// time, so a portable build factors the device's dense blocks 2.2-2.4x faster than
// Eigen's SSE2 LLT (170 and 460 dimensions, bench/RESULTS.md "ninth round").
class DenseCholesky {
 public:
  // Factors `a` (square) in place; false unless positive definite (or not finite).
  // `a` must outlive the solves below.
  bool Factor(Eigen::MatrixXd* a);
  // b = A⁻¹ b with the last factor (any number of columns).
  void SolveInPlace(Eigen::Ref<Eigen::MatrixXd> b) const;
  // L, the lower triangle of the factored matrix.
  Eigen::TriangularView<const Eigen::MatrixXd, Eigen::Lower> matrixL() const {
    return factor_->triangularView<Eigen::Lower>();
  }

 private:
  const Eigen::MatrixXd* factor_ = nullptr;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_DENSE_CHOLESKY_H_
