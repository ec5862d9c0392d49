#ifndef CSSLAM_ESTIMATOR_LINEAR_BLOCK_SPARSE_CHOLESKY_H_
#define CSSLAM_ESTIMATOR_LINEAR_BLOCK_SPARSE_CHOLESKY_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace csslam {

// L Lᵀ = A of a symmetric positive definite sparse matrix made of B x B blocks stored
// whole (every block of its pattern full, the diagonal blocks' upper triangles: the
// window solver's layout of SE(3) poses, B = 6), factored as stored (no permutation:
// the caller's order is fill-reducing) by an up-looking block Cholesky whose every
// operation is a fixed-size B x B product. Why not CHOLMOD: its simplicial factor
// works scalar by scalar and its supernodal one calls BLAS on supernodes of a few
// columns; on the device's 2,300-dimensional SE(3) windows (sphere2500 at W = 300, lnz
// about 110 k) the factorization was three quarters of a step (bench/RESULTS.md,
// "SE(3) on the device's path, second round").
class BlockSparseCholesky {
 public:
  // The symbolic analysis (block elimination tree, L's block pattern) of the leading
  // `size` columns of `upper` (compressed, upper triangle; their rows are all above
  // them) in blocks of `block_size` (3 or 6), kept while the pattern stays the same.
  // False, and no analysis, when that part is not made of whole blocks of that size.
  bool Analyze(const Eigen::SparseMatrix<double>& upper, int size, int block_size);
  // Numeric factorization of the analyzed part with its values from `values` (an
  // array of `upper`'s pattern: a damped copy); false unless positive definite.
  bool Factor(const Eigen::SparseMatrix<double>& upper, const double* values);
  // x = A⁻¹ b with the last factor, column by column.
  void Solve(const Eigen::MatrixXd& b, Eigen::MatrixXd* x) const;

  bool analyzed() const { return block_ > 0; }
  int analyses() const { return analyses_; }
  // Blocks of L below the diagonal (its block pattern's size).
  int lower_blocks() const { return static_cast<int>(l_row_.size()); }
  // Bytes of the factor's values: L's blocks below the diagonal, the diagonal blocks'
  // inverses and the solve's work blocks.
  std::int64_t Bytes() const {
    return static_cast<std::int64_t>(l_.size() + diagonal_inverse_.size() + work_.size()) *
           static_cast<std::int64_t>(sizeof(double));
  }

 private:
  template <int B>
  bool FactorBlocks(const Eigen::SparseMatrix<double>& upper, const double* values);
  template <int B>
  void SolveBlocks(double* x) const;
  // Whether `upper`'s leading `size` columns are whole blocks of `block`; their
  // off-diagonal block rows into a_start_/a_row_.
  bool ReadBlocks(const Eigen::SparseMatrix<double>& upper, int size, int block);

  int block_ = 0;   // B; 0: no analysis
  int blocks_ = 0;  // block columns
  int size_ = 0;
  int analyses_ = 0;
  std::vector<int> pattern_p_, pattern_i_;  // the analyzed columns' pattern
  // A's block columns: their off-diagonal block rows, ascending.
  std::vector<int> a_start_, a_row_;
  // L's block rows (row k: the block columns j < k of L(k, :), ascending) and each
  // one's slot in L's column storage.
  std::vector<int> row_start_, row_column_, row_slot_;
  // L's block columns below the diagonal: slots [l_start_[j], l_start_[j + 1]), their
  // block rows ascending; each slot a B x B column-major block.
  std::vector<int> l_start_, l_row_;
  std::vector<double> l_;
  std::vector<double> diagonal_inverse_;  // L(k, k)⁻¹ per block, B x B
  std::vector<double> work_;              // one B x B block per block row
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_BLOCK_SPARSE_CHOLESKY_H_
