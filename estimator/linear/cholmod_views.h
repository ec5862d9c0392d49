#ifndef CSSLAM_ESTIMATOR_LINEAR_CHOLMOD_VIEWS_H_
#define CSSLAM_ESTIMATOR_LINEAR_CHOLMOD_VIEWS_H_

#include <algorithm>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>
#include <suitesparse/cholmod.h>

namespace csslam {

// CHOLMOD views of Eigen storage (no copy): the matrices must outlive the views.

// A symmetric matrix stored as its upper triangle (compressed here, column-major).
inline cholmod_sparse CholmodViewOfUpper(Eigen::SparseMatrix<double>& upper) {
  upper.makeCompressed();
  cholmod_sparse view;
  view.nrow = upper.rows();
  view.ncol = upper.cols();
  view.nzmax = upper.nonZeros();
  view.p = upper.outerIndexPtr();
  view.i = upper.innerIndexPtr();
  view.x = upper.valuePtr();
  view.z = nullptr;
  view.nz = nullptr;
  view.stype = 1;  // upper triangle stored
  view.itype = CHOLMOD_INT;
  view.xtype = CHOLMOD_REAL;
  view.dtype = CHOLMOD_DOUBLE;
  view.sorted = 1;
  view.packed = 1;
  return view;
}

// A dense column-major matrix (right-hand sides).
inline cholmod_dense CholmodViewOf(Eigen::MatrixXd& dense) {
  cholmod_dense view;
  view.nrow = dense.rows();
  view.ncol = dense.cols();
  view.nzmax = dense.size();
  view.d = dense.rows();
  view.x = dense.data();
  view.z = nullptr;
  view.xtype = CHOLMOD_REAL;
  view.dtype = CHOLMOD_DOUBLE;
  return view;
}

// The pattern of a compressed matrix (int indices) that a CHOLMOD symbolic analysis was
// made for. Why: the analysis (ordering, elimination tree) depends on the pattern only,
// and the solvers factor the same pattern again and again (a second solve of a window,
// a relinearized core), so they keep it while the pattern matches.
class AnalyzedPattern {
 public:
  bool Matches(const cholmod_sparse& a) const {
    const int n = static_cast<int>(a.ncol);
    const int* p = static_cast<const int*>(a.p);
    const int* i = static_cast<const int*>(a.i);
    return p_.size() == static_cast<size_t>(n + 1) && std::equal(p, p + n + 1, p_.begin()) &&
           std::equal(i, i + p[n], i_.begin(), i_.end());
  }
  void Remember(const cholmod_sparse& a) {
    const int n = static_cast<int>(a.ncol);
    const int* p = static_cast<const int*>(a.p);
    p_.assign(p, p + n + 1);
    i_.assign(static_cast<const int*>(a.i), static_cast<const int*>(a.i) + p[n]);
  }

 private:
  std::vector<int> p_, i_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_CHOLMOD_VIEWS_H_
