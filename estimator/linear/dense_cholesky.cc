#include "estimator/linear/dense_cholesky.h"

#include <Eigen/Cholesky>
#include <glog/logging.h>

#include "estimator/linear/blas_threads.h"

#ifdef CSSLAM_LAPACK
extern "C" void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
#endif

namespace csslam {

bool DenseCholesky::Factor(Eigen::MatrixXd* a) {
  CHECK_EQ(a->rows(), a->cols());
  factor_ = a;
  const int n = static_cast<int>(a->rows());
  if (n == 0) return true;
#ifdef CSSLAM_LAPACK
  UseCallerThreadForBlas();
  const char lower = 'L';
  int info = 0;
  dpotrf_(&lower, &n, a->data(), &n, &info);
  const bool positive = info == 0;
#else
  const bool positive = Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>>(*a).info() == Eigen::Success;
#endif
  // Both let a NaN pivot through (OpenBLAS' dpotrf and Eigen test "<= 0" only); a NaN
  // anywhere in the lower triangle reaches a later pivot.
  return positive && a->diagonal().allFinite();
}

void DenseCholesky::SolveInPlace(Eigen::Ref<Eigen::MatrixXd> b) const {
  CHECK(factor_ != nullptr);
  matrixL().solveInPlace(b);
  factor_->transpose().triangularView<Eigen::Upper>().solveInPlace(b);
}

}  // namespace csslam
