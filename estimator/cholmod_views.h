#ifndef CSSLAM_ESTIMATOR_CHOLMOD_VIEWS_H_
#define CSSLAM_ESTIMATOR_CHOLMOD_VIEWS_H_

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

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_CHOLMOD_VIEWS_H_
