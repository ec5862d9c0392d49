#include "estimator/linear/block_cholesky.h"

#include <glog/logging.h>

#include "estimator/linear/schur_complement.h"

namespace csslam {
namespace {

SparseCholeskyOptions StoredOrderSimplicial() {
  SparseCholeskyOptions options;
  options.ordering = SparseCholeskyOptions::Ordering::kNatural;
  options.postorder = false;
  options.simplicial = true;
  return options;
}

}  // namespace

BlockCholesky::BlockCholesky() : sparse_(StoredOrderSimplicial()) {}

void BlockCholesky::Analyze(Eigen::SparseMatrix<double>& upper, int dense_start,
                            int min_dense, int block_size) {
  dimension_ = static_cast<int>(upper.cols());
  hybrid_ = min_dense > 0 && dimension_ - dense_start >= min_dense;
  sparse_size_ = hybrid_ ? dense_start : dimension_;
  blocked_ = false;
  if (sparse_size_ == 0) return;
  upper.makeCompressed();
  blocked_ = (block_size == 6 || block_size == 3) &&
             blocks_.Analyze(upper, sparse_size_, block_size);
  if (blocked_) return;
  CHECK(sparse_.Analyze({&upper, sparse_size_})) << "CHOLMOD analysis failed";
}

void BlockCholesky::SolveSparse(const Eigen::MatrixXd& b, Eigen::MatrixXd* x) {
  if (blocked_) {
    blocks_.Solve(b, x);
  } else {
    sparse_.Solve(b, x);
  }
}

bool BlockCholesky::Factor(Eigen::SparseMatrix<double>& upper, const double* values) {
  const int n = dimension_, ns = sparse_size_, nd = n - ns;
  if (ns > 0 && !(blocked_ ? blocks_.Factor(upper, values)
                            : sparse_.Factor({&upper, ns, values}) ==
                                  SparseCholesky::Outcome::kOk)) {
    return false;
  }
  if (!hybrid_) return true;
  const int* outer = upper.outerIndexPtr();
  const int* inner = upper.innerIndexPtr();
  touched_.clear();
  for (int j = 0; j < nd; ++j) {
    if (outer[ns + j + 1] > outer[ns + j] && inner[outer[ns + j]] < ns) touched_.push_back(j);
  }
  // H_SD's touched columns, dense (the solve's input) and sparse (the products'), both
  // from H's own columns: their sparse rows come first, sorted.
  const int touched = static_cast<int>(touched_.size());
  coupling_dense_.setZero(ns, touched);
  coupling_.resize(ns, touched);  // and emptied
  for (int k = 0; k < touched; ++k) {
    const int col = ns + touched_[k];
    coupling_.startVec(k);
    for (int e = outer[col]; e < outer[col + 1] && inner[e] < ns; ++e) {
      coupling_dense_(inner[e], k) = values[e];
      if (values[e] != 0.0) coupling_.insertBack(inner[e], k) = values[e];
    }
  }
  coupling_.finalize();
  // D's lower triangle: column col's last entries are its rows ns..col.
  schur_.resize(nd, nd);
  for (int j = 0; j < nd; ++j) {
    const double* column = values + outer[ns + j + 1] - (j + 1);
    for (int i = 0; i <= j; ++i) schur_(j, i) = column[i];
  }
  if (!touched_.empty()) SolveSparse(coupling_dense_, &w_);
  SubtractSchurUpdate(coupling_, touched_, w_, &schur_);
  return cholesky_.Factor(&schur_);
}

bool BlockCholesky::Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x) {
  const int n = static_cast<int>(b.size()), ns = sparse_size_;
  x->resize(n);
  if (ns > 0) {
    rhs_ = b.head(ns);
    SolveSparse(rhs_, &y_);
    x->head(ns) = y_.col(0);
  }
  if (hybrid_) {
    Eigen::VectorXd dense_part = b.tail(n - ns);
    const Eigen::VectorXd reduction = coupling_.transpose() * x->head(ns);
    for (size_t k = 0; k < touched_.size(); ++k) dense_part[touched_[k]] -= reduction[k];
    cholesky_.SolveInPlace(dense_part);
    x->tail(n - ns) = dense_part;
    for (size_t k = 0; k < touched_.size(); ++k) {
      x->head(ns) -= w_.col(static_cast<int>(k)) * dense_part[touched_[k]];
    }
  }
  return x->allFinite();
}

}  // namespace csslam
