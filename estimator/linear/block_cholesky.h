#ifndef CSSLAM_ESTIMATOR_LINEAR_BLOCK_CHOLESKY_H_
#define CSSLAM_ESTIMATOR_LINEAR_BLOCK_CHOLESKY_H_

#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "estimator/linear/block_sparse_cholesky.h"
#include "estimator/linear/dense_cholesky.h"
#include "estimator/linear/sparse_cholesky.h"

namespace csslam {

// The factorization of a symmetric positive definite H = [H_SS H_SD; H_DS H_DD] whose
// trailing block D is dense (a summary prior): CHOLMOD factors the sparse H_SS,
// DenseCholesky the Schur complement H_DD − H_DS H_SS⁻¹ H_SD, formed over the columns of
// D that S reaches (the others have H_SD = 0). Why: CHOLMOD's simplicial factor of a
// dense block runs at a fraction of a dense blocked LLᵀ's speed. With D empty (or
// smaller than `min_dense`) it is CHOLMOD's factor of all of H. H is laid out
// fill-reducing by the caller: CHOLMOD factors it as stored (natural ordering). A sparse
// block made of whole 6 x 6 or 3 x 3 blocks (SE(3) or SE(2) poses) is factored by
// BlockSparseCholesky instead of CHOLMOD.
class BlockCholesky {
 public:
  BlockCholesky();

  // The symbolic analysis of `upper` (H's upper triangle, compressed) with D =
  // [dense_start, n) when that holds at least `min_dense` dimensions (0: never dense),
  // kept while the sparse block's pattern stays the same. `block_size` 6 or 3: the
  // sparse block is SE(3) (SE(2)) poses' 6 x 6 (3 x 3) blocks, factored by
  // BlockSparseCholesky when its pattern is made of whole blocks (else, and with 0, by
  // CHOLMOD). Why: on SE(3) windows it factors 3.5-6x faster than CHOLMOD's simplicial
  // factor (bench/RESULTS.md, "SE(3) on the device's path, second round"), on M3500's
  // SE(2) windows 2.5x, with its analysis twice as fast ("One device path, 6th round";
  // the results then differ from CHOLMOD's by rounding).
  void Analyze(Eigen::SparseMatrix<double>& upper, int dense_start, int min_dense,
               int block_size = 0);
  // Factors `upper` with its values replaced by `values` (the same pattern: a damped
  // copy); false unless positive definite.
  bool Factor(Eigen::SparseMatrix<double>& upper, const double* values);
  // x = H⁻¹ b with the last factor; false when it is not finite.
  bool Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x);

  // A fill-reducing ordering of a pattern (SparseCholesky::AmdOrdering), with this
  // factor's workspace.
  bool AmdOrdering(int n, const int* column_starts, const int* rows, int* permutation) {
    return sparse_.AmdOrdering(n, column_starts, rows, permutation);
  }
  int dense_dimension() const { return hybrid_ ? dimension_ - sparse_size_ : 0; }
  int analyses() const { return sparse_.analyses() + blocks_.analyses(); }
  // The sparse block is factored by BlockSparseCholesky (Analyze's block_size).
  bool blocked() const { return blocked_; }

 private:
  // x = H_SS⁻¹ b by whichever factors H_SS.
  void SolveSparse(const Eigen::MatrixXd& b, Eigen::MatrixXd* x);

  SparseCholesky sparse_;
  BlockSparseCholesky blocks_;
  bool blocked_ = false;
  int dimension_ = 0;
  bool hybrid_ = false;
  int sparse_size_ = 0;
  std::vector<int> touched_;              // D's columns with entries in S's rows
  Eigen::MatrixXd coupling_dense_;        // H_SD's touched columns (the solve's input)
  Eigen::SparseMatrix<double> coupling_;  // the same, sparse
  Eigen::MatrixXd w_;                     // H_SS⁻¹ coupling
  Eigen::MatrixXd schur_;                 // lower triangle; its factor in place
  DenseCholesky cholesky_;
  Eigen::MatrixXd rhs_, y_;               // Solve's scratch
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_BLOCK_CHOLESKY_H_
