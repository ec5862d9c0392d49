#include "estimator/linear/partial_cholesky.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <glog/logging.h>

namespace csslam {

Status PartialCholesky::Analyze(const Eigen::SparseMatrix<double>& upper) {
  n_ = 0;
  factored_ = false;
  if (!upper.isCompressed() || upper.rows() != upper.cols()) {
    return Status::Error("partial Cholesky: the matrix must be square and compressed");
  }
  const int n = static_cast<int>(upper.cols());
  const int* outer = upper.outerIndexPtr();
  const int* inner = upper.innerIndexPtr();
  for (int k = 0; k < n; ++k) {
    const int begin = outer[k];
    const int end = outer[k + 1];
    bool ok = end > begin && inner[end - 1] == k;
    for (int p = begin + 1; ok && p < end; ++p) ok = inner[p - 1] < inner[p];
    if (!ok) {
      return Status::Error("partial Cholesky: column " + std::to_string(k) +
                           " is not an upper column with ascending rows ending on its "
                           "diagonal");
    }
  }
  a_start_.assign(outer, outer + n + 1);
  a_row_.assign(inner, inner + outer[n]);
  // The elimination tree (Liu's algorithm, with path compression).
  parent_.assign(n, -1);
  std::vector<int> ancestor(n, -1);
  for (int k = 0; k < n; ++k) {
    for (int p = outer[k]; p < outer[k + 1] - 1; ++p) {
      for (int r = inner[p]; r != -1 && r < k;) {
        const int next = ancestor[r];
        ancestor[r] = k;
        if (next == -1) {
          parent_[r] = k;
          break;
        }
        r = next;
      }
    }
  }
  // Row k of L: the reach of A(0:k, k)'s rows up the tree, ascending (a topological
  // order: a parent comes after its children).
  std::vector<int> flag(n, -1), count(n, 0);
  row_start_.assign(1, 0);
  row_column_.clear();
  for (int k = 0; k < n; ++k) {
    flag[k] = k;
    const size_t first = row_column_.size();
    for (int p = outer[k]; p < outer[k + 1] - 1; ++p) {
      for (int r = inner[p]; flag[r] != k; r = parent_[r]) {
        flag[r] = k;
        row_column_.push_back(r);
      }
    }
    std::sort(row_column_.begin() + static_cast<std::ptrdiff_t>(first), row_column_.end());
    for (size_t e = first; e < row_column_.size(); ++e) ++count[row_column_[e]];
    row_start_.push_back(static_cast<int>(row_column_.size()));
  }
  // L's columns (the diagonal first, then rows ascending as the rows come), and each
  // row entry's slot; the work of each row.
  l_start_.assign(n + 1, 0);
  for (int j = 0; j < n; ++j) l_start_[j + 1] = l_start_[j] + 1 + count[j];
  l_row_.assign(l_start_[n], -1);
  l_.assign(l_start_[n], 0.0);
  std::vector<int> next(n);
  for (int j = 0; j < n; ++j) {
    l_row_[l_start_[j]] = j;
    next[j] = l_start_[j] + 1;
  }
  row_slot_.resize(row_column_.size());
  row_work_.assign(n, 0);
  full_work_ = 0;
  for (int k = 0; k < n; ++k) {
    std::int64_t work = 1;
    for (int e = row_start_[k]; e < row_start_[k + 1]; ++e) {
      const int j = row_column_[e];
      const int slot = next[j]++;
      l_row_[slot] = k;
      row_slot_[e] = slot;
      work += slot - l_start_[j];  // the column's rows above k, and the square
    }
    row_work_[k] = work;
    full_work_ += work;
  }
  x_.assign(n, 0.0);
  mark_.assign(n, 0);
  n_ = n;
  failed_row_ = n;
  rows_computed_ = 0;
  last_work_ = 0;
  return Status::Ok();
}

bool PartialCholesky::Matches(const Eigen::SparseMatrix<double>& upper) const {
  const int n = static_cast<int>(upper.cols());
  if (!upper.isCompressed() || n != n_ || upper.rows() != n ||
      a_start_.size() != static_cast<size_t>(n + 1)) {
    return false;
  }
  const int* outer = upper.outerIndexPtr();
  const int* inner = upper.innerIndexPtr();
  return std::equal(outer, outer + n + 1, a_start_.begin()) &&
         std::equal(inner, inner + outer[n], a_row_.begin(), a_row_.end());
}

bool PartialCholesky::Row(int k, const double* values, std::int64_t* work) {
  const int diagonal = a_start_[k + 1] - 1;
  for (int p = a_start_[k]; p < diagonal; ++p) x_[a_row_[p]] = values[p];
  double d = values[diagonal];
  // L(0:k, 0:k) l = A(0:k, k), column by column over the row's pattern: every row the
  // updates reach lies in it (fill), so x_ is left zero.
  for (int e = row_start_[k]; e < row_start_[k + 1]; ++e) {
    const int j = row_column_[e];
    const int slot = row_slot_[e];
    const double lkj = x_[j] / l_[l_start_[j]];
    x_[j] = 0.0;
    for (int p = l_start_[j] + 1; p < slot; ++p) x_[l_row_[p]] -= l_[p] * lkj;
    l_[slot] = lkj;
    d -= lkj * lkj;
  }
  *work += row_work_[k];
  if (!(d > 0.0) || !std::isfinite(d)) return false;
  l_[l_start_[k]] = std::sqrt(d);
  return true;
}

bool PartialCholesky::Factor(const double* values) {
  CHECK(values != nullptr || n_ == 0);
  factored_ = false;
  last_work_ = 0;
  rows_computed_ = 0;
  for (int k = 0; k < n_; ++k) {
    ++rows_computed_;
    if (!Row(k, values, &last_work_)) {
      failed_row_ = k;
      return false;
    }
  }
  failed_row_ = n_;
  factored_ = true;
  return true;
}

bool PartialCholesky::Refactor(const double* values, const std::vector<int>& changed) {
  if (!factored_) return Factor(values);
  // The changed columns' paths to the root, marked; then their rows in increasing order
  // (a row needs only rows before it: kept ones, or ones recomputed just before).
  std::vector<int> rows;
  for (const int c : changed) {
    CHECK(c >= 0 && c < n_) << "partial Cholesky: changed column " << c << " of " << n_;
    for (int r = c; r != -1 && !mark_[r]; r = parent_[r]) {
      mark_[r] = 1;
      rows.push_back(r);
    }
  }
  std::sort(rows.begin(), rows.end());
  for (const int r : rows) mark_[r] = 0;
  factored_ = false;
  last_work_ = 0;
  rows_computed_ = 0;
  for (const int k : rows) {
    ++rows_computed_;
    if (!Row(k, values, &last_work_)) {
      failed_row_ = k;
      return false;
    }
  }
  failed_row_ = n_;
  factored_ = true;
  return true;
}

void PartialCholesky::Solve(const Eigen::VectorXd& b, Eigen::VectorXd* x) const {
  CHECK(factored_) << "partial Cholesky: Solve without a factor";
  CHECK_EQ(b.size(), n_);
  *x = b;
  double* y = x->data();
  for (int j = 0; j < n_; ++j) {  // L y = b
    y[j] /= l_[l_start_[j]];
    const double yj = y[j];
    for (int p = l_start_[j] + 1; p < l_start_[j + 1]; ++p) y[l_row_[p]] -= l_[p] * yj;
  }
  for (int j = n_ - 1; j >= 0; --j) {  // Lᵀ x = y
    double sum = y[j];
    for (int p = l_start_[j] + 1; p < l_start_[j + 1]; ++p) sum -= l_[p] * y[l_row_[p]];
    y[j] = sum / l_[l_start_[j]];
  }
}

std::int64_t PartialCholesky::Bytes() const {
  const std::int64_t ints = static_cast<std::int64_t>(
      a_start_.size() + a_row_.size() + parent_.size() + l_start_.size() + l_row_.size() +
      row_start_.size() + row_column_.size() + row_slot_.size());
  return ints * static_cast<std::int64_t>(sizeof(int)) +
         static_cast<std::int64_t>(l_.size() + x_.size() + row_work_.size()) *
             static_cast<std::int64_t>(sizeof(double)) +
         static_cast<std::int64_t>(mark_.size());
}

}  // namespace csslam
