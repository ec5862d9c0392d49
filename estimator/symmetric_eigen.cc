#include "estimator/symmetric_eigen.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Eigenvalues>

#include "estimator/linear/blas_threads.h"

#ifdef CSSLAM_LAPACK
extern "C" void dsyevd_(const char* jobz, const char* uplo, const int* n, double* a,
                        const int* lda, double* w, double* work, const int* lwork,
                        int* iwork, const int* liwork, int* info);
extern "C" void dsyevr_(const char* jobz, const char* range, const char* uplo, const int* n,
                        double* a, const int* lda, const double* vl, const double* vu,
                        const int* il, const int* iu, const double* abstol, int* m,
                        double* w, double* z, const int* ldz, int* isuppz, double* work,
                        const int* lwork, int* iwork, const int* liwork, int* info);
#endif

namespace csslam {

bool SymmetricEigen::Compute(const Eigen::MatrixXd& a, bool vectors) {
  values_.resize(0);
  vectors_.resize(0, 0);
  if (a.rows() != a.cols() || !a.allFinite()) return false;
  const int n = static_cast<int>(a.rows());
  if (n == 0) return true;
#ifdef CSSLAM_LAPACK
  UseCallerThreadForBlas();
  Eigen::MatrixXd work_matrix = a;  // overwritten by the eigenvectors
  values_.resize(n);
  const char job = vectors ? 'V' : 'N', lower = 'L';
  int info = 0, lwork = -1, liwork = -1, iwork_size = 0;
  double work_size = 0.0;
  dsyevd_(&job, &lower, &n, work_matrix.data(), &n, values_.data(), &work_size, &lwork,
          &iwork_size, &liwork, &info);  // the workspace query
  if (info != 0) return false;
  lwork = std::max(1, static_cast<int>(work_size));
  liwork = std::max(1, iwork_size);
  std::vector<double> work(lwork);
  std::vector<int> iwork(liwork);
  dsyevd_(&job, &lower, &n, work_matrix.data(), &n, values_.data(), work.data(), &lwork,
          iwork.data(), &liwork, &info);
  if (info != 0) return false;
  if (vectors) vectors_ = std::move(work_matrix);
#else
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(
      a, vectors ? Eigen::ComputeEigenvectors : Eigen::EigenvaluesOnly);
  if (solver.info() != Eigen::Success) return false;
  values_ = solver.eigenvalues();
  if (vectors) vectors_ = solver.eigenvectors();
#endif
  return values_.allFinite();
}

bool SymmetricEigen::ComputeBelow(const Eigen::MatrixXd& a, double upper) {
  values_.resize(0);
  vectors_.resize(0, 0);
  if (a.rows() != a.cols() || !a.allFinite() || std::isnan(upper)) return false;
  const int n = static_cast<int>(a.rows());
  if (n == 0) return true;
#ifdef CSSLAM_LAPACK
  UseCallerThreadForBlas();
  Eigen::MatrixXd work_matrix = a;  // destroyed
  // dsyevr's range is (vl, vu]: every eigenvalue is above vl = -inf; vu is the largest
  // double below `upper`, so that an eigenvalue equal to it is left out.
  const double vl = -std::numeric_limits<double>::infinity();
  const double vu = std::nextafter(upper, -std::numeric_limits<double>::infinity());
  const char job = 'V', range = 'V', lower = 'L';
  const int unused = 0;
  const double abstol = 0.0;  // LAPACK's default accuracy
  int found = 0, info = 0, lwork = -1, liwork = -1, iwork_size = 0;
  double work_size = 0.0;
  Eigen::VectorXd values(n);
  Eigen::MatrixXd vectors(n, n);
  std::vector<int> support(2 * n);
  dsyevr_(&job, &range, &lower, &n, work_matrix.data(), &n, &vl, &vu, &unused, &unused,
          &abstol, &found, values.data(), vectors.data(), &n, support.data(), &work_size,
          &lwork, &iwork_size, &liwork, &info);  // the workspace query
  if (info != 0) return false;
  lwork = std::max(1, static_cast<int>(work_size));
  liwork = std::max(1, iwork_size);
  std::vector<double> work(lwork);
  std::vector<int> iwork(liwork);
  dsyevr_(&job, &range, &lower, &n, work_matrix.data(), &n, &vl, &vu, &unused, &unused,
          &abstol, &found, values.data(), vectors.data(), &n, support.data(), work.data(),
          &lwork, iwork.data(), &liwork, &info);
  if (info != 0) return false;
  values_ = values.head(found);
  vectors_ = vectors.leftCols(found);
#else
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(a);
  if (solver.info() != Eigen::Success) return false;
  int found = 0;
  while (found < n && solver.eigenvalues()[found] < upper) ++found;
  values_ = solver.eigenvalues().head(found);
  vectors_ = solver.eigenvectors().leftCols(found);
#endif
  return values_.allFinite() && vectors_.allFinite();
}

}  // namespace csslam
