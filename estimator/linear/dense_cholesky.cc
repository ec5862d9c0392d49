#include "estimator/linear/dense_cholesky.h"

#include <Eigen/Cholesky>
#include <glog/logging.h>

#ifdef CSSLAM_LAPACK
extern "C" void dpotrf_(const char* uplo, const int* n, double* a, const int* lda, int* info);
extern "C" void dtrsm_(const char* side, const char* uplo, const char* transa, const char* diag,
                       const int* m, const int* n, const double* alpha, const double* a,
                       const int* lda, double* b, const int* ldb);
extern "C" void dsyrk_(const char* uplo, const char* trans, const int* n, const int* k,
                       const double* alpha, const double* a, const int* lda, const double* beta,
                       double* c, const int* ldc);
#endif

namespace csslam {

bool DenseCholesky::Factor(Eigen::MatrixXd* a) {
  CHECK_EQ(a->rows(), a->cols());
  factor_ = a;
  const int n = static_cast<int>(a->rows());
  if (n == 0) return true;
#ifdef CSSLAM_LAPACK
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

bool DenseCholesky::FactorTrailing(Eigen::MatrixXd* a, int factored) {
  CHECK_EQ(a->rows(), a->cols());
  const int n = static_cast<int>(a->rows());
  CHECK_GE(factored, 0);
  CHECK_LE(factored, n);
  if (factored == 0) return Factor(a);
  factor_ = a;
  const int f = factored, c = n - f;
  if (c == 0) return a->diagonal().allFinite();
#ifdef CSSLAM_LAPACK
  const char right = 'R', lower = 'L', transposed = 'T', plain = 'N';
  const double one = 1.0, minus_one = -1.0;
  double* l_uu = a->data();
  double* l_cu = a->data() + f;                            // (f, 0)
  double* a_cc = a->data() + f + static_cast<std::ptrdiff_t>(f) * n;  // (f, f)
  dtrsm_(&right, &lower, &transposed, &plain, &c, &f, &one, l_uu, &n, l_cu, &n);
  dsyrk_(&lower, &plain, &c, &f, &minus_one, l_cu, &n, &one, a_cc, &n);
  int info = 0;
  dpotrf_(&lower, &c, a_cc, &n, &info);
  const bool positive = info == 0;
#else
  auto l_cu = a->block(f, 0, c, f);
  a->topLeftCorner(f, f).triangularView<Eigen::Lower>().transpose().solveInPlace<Eigen::OnTheRight>(l_cu);
  a->bottomRightCorner(c, c).selfadjointView<Eigen::Lower>().rankUpdate(l_cu, -1.0);
  Eigen::Ref<Eigen::MatrixXd> a_cc = a->bottomRightCorner(c, c);
  const bool positive = Eigen::LLT<Eigen::Ref<Eigen::MatrixXd>>(a_cc).info() == Eigen::Success;
#endif
  return positive && a->diagonal().allFinite();
}

void DenseCholesky::SolveInPlace(Eigen::Ref<Eigen::MatrixXd> b) const {
  CHECK(factor_ != nullptr);
  matrixL().solveInPlace(b);
  factor_->transpose().triangularView<Eigen::Upper>().solveInPlace(b);
}

}  // namespace csslam
