#ifndef CSSLAM_ESTIMATOR_SYMMETRIC_EIGEN_H_
#define CSSLAM_ESTIMATOR_SYMMETRIC_EIGEN_H_

#include <Eigen/Core>

namespace csslam {

// The eigen-decomposition A = V diag(λ) Vᵀ of a dense symmetric matrix (its lower
// triangle is read), eigenvalues ascending, by LAPACK's divide-and-conquer dsyevd when
// csslam is built with CSSLAM_LAPACK (the default), else by Eigen's
// SelfAdjointEigenSolver. Why LAPACK: a device falls back to the eigen-decomposition of
// a summary prior that is ill conditioned (470 dimensions on M3500), and on the
// OpenBLAS that scripts/setup.sh installs dsyevd takes 22 ms there against Eigen's 96
// (bench/RESULTS.md, "ninth round"), the p99 of a summary's application.
class SymmetricEigen {
 public:
  // False when the input is not square and finite or the iteration did not converge.
  bool Compute(const Eigen::MatrixXd& a, bool vectors = true);
  // Only the eigenpairs with eigenvalue below `upper` (ascending; none is not an error),
  // by LAPACK's dsyevr on that range (else Eigen's whole decomposition, selected). Why:
  // an eigenvalue floor changes only the few directions below it, and their pairs cost
  // the tridiagonal reduction and O(n²) per vector instead of dsyevd's full back-
  // transformation (a device floors a condensed prior of up to 600 dimensions in its
  // step: bench/RESULTS.md, "Right in 3D, fifth round").
  bool ComputeBelow(const Eigen::MatrixXd& a, double upper);
  const Eigen::VectorXd& eigenvalues() const { return values_; }
  // The eigenvectors as columns, in the eigenvalues' order (empty without `vectors`).
  const Eigen::MatrixXd& eigenvectors() const { return vectors_; }

 private:
  Eigen::VectorXd values_;
  Eigen::MatrixXd vectors_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_SYMMETRIC_EIGEN_H_
