#ifndef CSSLAM_ESTIMATOR_LINEAR_PARTIAL_CHOLESKY_H_
#define CSSLAM_ESTIMATOR_LINEAR_PARTIAL_CHOLESKY_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include "base/status.h"

namespace csslam {

// L Lᵀ = A of a symmetric positive definite sparse matrix, given by its upper triangle
// in compressed columns and factored as stored (the caller's order is fill-reducing),
// that can be *partly refactored*: after the upper triangle's values changed in some
// columns, only the rows of L on those columns' elimination-tree paths to the root are
// recomputed (row k of L depends on A(0:k, k) and its descendants' rows), the rest
// kept. Why: on
// the server a cycle's new steps and moved variables touch a small part of the map; with
// the recent variables ordered last their paths are short, and refactoring them is what
// iSAM2 does on its Bayes tree (bench/RESULTS.md, "Incremental server, fourth round").
// Up-looking (row k of L from rows < k), scalar; rows are computed in increasing order,
// so a partial refactorization gives the full one's values exactly (the same
// operations in the same order).
class PartialCholesky {
 public:
  // The symbolic analysis (elimination tree, L's pattern) of `upper` (n x n, compressed,
  // each column's rows ascending and ending with its diagonal). Fails naming the column
  // whose pattern is not such.
  Status Analyze(const Eigen::SparseMatrix<double>& upper);
  // Whether `upper` has the analyzed pattern.
  bool Matches(const Eigen::SparseMatrix<double>& upper) const;

  // The whole factor from `values` (an array of the analyzed pattern). False, with
  // failed_row() set, unless positive definite.
  bool Factor(const double* values);
  // The rows on the paths from `changed` (the upper triangle's columns whose values
  // differ from the last Factor/Refactor's) to the root, from `values`; the others
  // kept. Same result and
  // failure as Factor(values) when the last factorization succeeded (otherwise it is
  // one: a failed factor has no rows to keep).
  bool Refactor(const double* values, const std::vector<int>& changed);

  // x = A⁻¹ b with the last (successful) factor.
  void Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x) const;

  int size() const { return n_; }
  int failed_row() const { return failed_row_; }  // size() when the last one succeeded
  std::int64_t lower_nonzeros() const { return static_cast<std::int64_t>(l_row_.size()); }
  // The last Factor/Refactor's rows computed and its multiply-adds (flops / 2), and a
  // whole factorization's: a partial refactorization's share of the work.
  int rows_computed() const { return rows_computed_; }
  std::int64_t last_work() const { return last_work_; }
  std::int64_t full_work() const { return full_work_; }
  // The elimination tree (parent of each column; -1 for a root).
  const std::vector<int>& parent() const { return parent_; }
  std::int64_t Bytes() const;

 private:
  // Row k of L from A's column k (`values`); its multiply-adds into *work.
  bool Row(int k, const double* values, std::int64_t* work);

  int n_ = 0;
  bool factored_ = false;
  int failed_row_ = 0;
  int rows_computed_ = 0;
  std::int64_t last_work_ = 0, full_work_ = 0;
  std::vector<int> a_start_, a_row_;  // the analyzed pattern
  std::vector<int> parent_;
  // L by columns: column j's entries [l_start_[j], l_start_[j + 1]), its diagonal first,
  // then its rows ascending.
  std::vector<int> l_start_, l_row_;
  std::vector<double> l_;
  // L by rows (below the diagonal): row k's columns ascending and their slots in l_.
  std::vector<int> row_start_, row_column_, row_slot_;
  std::vector<std::int64_t> row_work_;  // each row's multiply-adds
  mutable std::vector<double> x_;       // dense work row
  std::vector<char> mark_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_PARTIAL_CHOLESKY_H_
