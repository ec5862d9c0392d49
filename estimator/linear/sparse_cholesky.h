#ifndef CSSLAM_ESTIMATOR_LINEAR_SPARSE_CHOLESKY_H_
#define CSSLAM_ESTIMATOR_LINEAR_SPARSE_CHOLESKY_H_

#include <cstdint>
#include <memory>

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace csslam {

struct SparseCholeskyOptions {
  enum class Ordering {
    kAmd,        // one AMD ordering
    kNatural,    // the matrix's own order (it comes fill-reducing already)
    kGiven,      // the permutation passed to Analyze
    kAutomatic,  // CHOLMOD's default choice (AMD, METIS where it pays)
  };
  Ordering ordering = Ordering::kAmd;
  // Simplicial (column by column) instead of CHOLMOD's automatic choice. Why: the
  // device's systems carry a dense prior block, where the supernodal method's many small
  // BLAS calls cost more than they save.
  bool simplicial = false;
  // The elimination tree's postorder (CHOLMOD's default); off keeps a trailing block
  // last, as the Schur complement read off the factor needs.
  bool postorder = true;
  // LLᵀ, not LDLᵀ, as the stored factor (the Schur complement reads L's columns).
  bool final_ll = false;
  // CHOLMOD's choice of method by the factor's flops per nonzero: supernodal (BLAS on
  // dense blocks) where it pays, simplicial otherwise; either way the factor ends as
  // simplicial LLᵀ columns (LowerColumns), a supernodal one converted, which drops its
  // analysis (the next Factor analyzes again); not with `simplicial`. Why: the
  // server's marginal factors the history with its boundary last, whose rows fill in
  // densely on big maps, where BLAS is about twice as fast; on small maps the
  // column-by-column method stays the faster.
  bool supernodal_if_dense = false;
};

// L Lᵀ = P A Pᵀ of a symmetric positive definite sparse matrix, given by its upper
// triangle in compressed columns, with CHOLMOD (the only caller of CHOLMOD in the
// project). The symbolic analysis (ordering, elimination tree) is kept while the next
// matrix has the same pattern: the device factors the same pattern again and again (a
// relinearized core, a second solve of a window). A matrix may be given as its leading
// `size` columns (its trailing block factored elsewhere), with values from another
// array of the same pattern (a damped copy).
class SparseCholesky {
 public:
  explicit SparseCholesky(const SparseCholeskyOptions& options = SparseCholeskyOptions());
  ~SparseCholesky();
  SparseCholesky(const SparseCholesky&) = delete;
  SparseCholesky& operator=(const SparseCholesky&) = delete;

  // The leading `size` columns (-1: all) of `upper` (compressed; their rows are all
  // above them, so they are a matrix of their own).
  struct Matrix {
    Eigen::SparseMatrix<double>* upper = nullptr;
    int size = -1;
    const double* values = nullptr;  // null: upper's own
  };

  // Symbolic analysis, kept when the last one was of the same pattern (with kGiven,
  // `permutation`: P's row k is the matrix's row permutation[k]; kept when it is the
  // same permutation too). False on failure.
  bool Analyze(const Matrix& matrix, const int* permutation = nullptr);
  // Numeric factorization of a matrix of the analyzed pattern (Analyze first).
  enum class Outcome { kOk, kNotPositiveDefinite, kFailed };
  Outcome Factor(const Matrix& matrix);
  // Analyze then Factor.
  Outcome AnalyzeAndFactor(const Matrix& matrix, const int* permutation = nullptr);
  // *solution = A⁻¹ rhs with the last factor (rhs.rows() = its dimension).
  void Solve(const Eigen::MatrixXd& rhs, Eigen::MatrixXd* solution);
  Eigen::MatrixXd Solve(const Eigen::MatrixXd& rhs) {
    Eigen::MatrixXd solution;
    Solve(rhs, &solution);
    return solution;
  }
  // The first column where the last factorization failed (its dimension when it did not).
  int failed_column() const;
  // A fill-reducing (AMD) ordering of the symmetric pattern given by the upper triangle's
  // compressed columns (n columns; a non-empty `rows`); false on failure.
  bool AmdOrdering(int n, const int* column_starts, const int* rows, int* permutation);
  // The same with constraints (CAMD): variable i goes into set constraints[i] >= 0 and
  // the sets are ordered in increasing order, each fill-reducing given the others (a
  // Schur complement's eliminated block ordered knowing the kept block comes last).
  bool ConstrainedAmdOrdering(int n, const int* column_starts, const int* rows,
                              const int* constraints, int* permutation);

  // The factor's columns, for a Schur complement read off L (simplicial LLᵀ only:
  // final_ll or supernodal_if_dense): column j's rows rows[starts[j] ..< starts[j] +
  // counts[j]], diagonal first (explicit zeros possible after a supernodal factor).
  struct Columns {
    const int* starts = nullptr;
    const int* counts = nullptr;
    const int* rows = nullptr;
    const double* values = nullptr;
  };
  Columns LowerColumns() const;

  int analyses() const { return analyses_; }  // symbolic analyses made
  std::int64_t Bytes() const;                 // the factor's values and indices

 private:
  struct Impl;
  SparseCholeskyOptions options_;
  std::unique_ptr<Impl> impl_;
  int analyses_ = 0;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_SPARSE_CHOLESKY_H_
