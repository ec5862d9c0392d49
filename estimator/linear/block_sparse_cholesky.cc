#include "estimator/linear/block_sparse_cholesky.h"

#include <algorithm>

#include <Eigen/Cholesky>
#include <glog/logging.h>

namespace csslam {

bool BlockSparseCholesky::ReadBlocks(const Eigen::SparseMatrix<double>& upper, int size,
                                     int block) {
  if (size <= 0 || size % block != 0 || !upper.isCompressed()) return false;
  const int* outer = upper.outerIndexPtr();
  const int* inner = upper.innerIndexPtr();
  const int blocks = size / block;
  a_start_.assign(1, 0);
  a_row_.clear();
  for (int k = 0; k < blocks; ++k) {
    const int first = k * block;
    const int off = outer[first + 1] - outer[first] - 1;  // rows above the diagonal block
    if (off < 0 || off % block != 0) return false;
    for (int c = 0; c < block; ++c) {
      const int* rows = inner + outer[first + c];
      if (outer[first + c + 1] - outer[first + c] != off + c + 1) return false;
      for (int e = 0; e < off; ++e) {
        if (rows[e] != inner[outer[first] + e]) return false;  // the block's columns agree
      }
      for (int r = 0; r <= c; ++r) {
        if (rows[off + r] != first + r) return false;  // the diagonal block's triangle
      }
    }
    const int* rows = inner + outer[first];
    for (int g = 0; g < off; g += block) {
      const int row = rows[g];
      if (row % block != 0 || (g > 0 && row <= rows[g - 1])) return false;
      for (int r = 1; r < block; ++r) {
        if (rows[g + r] != row + r) return false;
      }
      a_row_.push_back(row / block);
    }
    a_start_.push_back(static_cast<int>(a_row_.size()));
  }
  return true;
}

bool BlockSparseCholesky::Analyze(const Eigen::SparseMatrix<double>& upper, int size,
                                  int block_size) {
  CHECK(block_size == 3 || block_size == 6) << "block size " << block_size;
  const int* outer = upper.outerIndexPtr();
  const int* inner = upper.innerIndexPtr();
  if (block_ == block_size && size_ == size && upper.isCompressed() &&
      pattern_p_.size() == static_cast<size_t>(size + 1) &&
      std::equal(outer, outer + size + 1, pattern_p_.begin()) &&
      std::equal(inner, inner + outer[size], pattern_i_.begin(), pattern_i_.end())) {
    return true;
  }
  block_ = 0;
  if (!ReadBlocks(upper, size, block_size)) return false;
  ++analyses_;
  const int blocks = size / block_size;
  // The block elimination tree (Liu's algorithm, with path compression).
  std::vector<int> parent(blocks, -1), ancestor(blocks, -1);
  for (int k = 0; k < blocks; ++k) {
    for (int e = a_start_[k]; e < a_start_[k + 1]; ++e) {
      for (int r = a_row_[e]; r != -1 && r < k;) {
        const int next = ancestor[r];
        ancestor[r] = k;
        if (next == -1) {
          parent[r] = k;
          break;
        }
        r = next;
      }
    }
  }
  // L's row k: the reach of A(:, k)'s rows up the tree (to k); then its columns.
  std::vector<int> mark(blocks, -1), rows;
  row_start_.assign(1, 0);
  std::vector<int> row_block;
  std::vector<int> count(blocks, 0);
  for (int k = 0; k < blocks; ++k) {
    mark[k] = k;
    rows.clear();
    for (int e = a_start_[k]; e < a_start_[k + 1]; ++e) {
      for (int j = a_row_[e]; mark[j] != k; j = parent[j]) {
        mark[j] = k;
        rows.push_back(j);
      }
    }
    std::sort(rows.begin(), rows.end());
    for (const int j : rows) ++count[j];
    row_block.insert(row_block.end(), rows.begin(), rows.end());
    row_start_.push_back(static_cast<int>(row_block.size()));
  }
  l_start_.assign(blocks + 1, 0);
  for (int j = 0; j < blocks; ++j) l_start_[j + 1] = l_start_[j] + count[j];
  l_row_.resize(row_block.size());
  row_slot_.resize(row_block.size());
  std::vector<int> next(l_start_.begin(), l_start_.end() - 1);
  for (int k = 0; k < blocks; ++k) {
    for (int e = row_start_[k]; e < row_start_[k + 1]; ++e) {
      const int slot = next[row_block[e]]++;
      l_row_[slot] = k;
      row_slot_[e] = slot;
    }
  }
  const int bb = block_size * block_size;
  l_.assign(static_cast<size_t>(row_block.size()) * bb, 0.0);
  diagonal_inverse_.assign(static_cast<size_t>(blocks) * bb, 0.0);
  work_.assign(static_cast<size_t>(blocks) * bb, 0.0);
  row_column_ = std::move(row_block);
  pattern_p_.assign(outer, outer + size + 1);
  pattern_i_.assign(inner, inner + outer[size]);
  block_ = block_size;
  blocks_ = blocks;
  size_ = size;
  return true;
}

template <int B>
bool BlockSparseCholesky::FactorBlocks(const Eigen::SparseMatrix<double>& upper,
                                       const double* values) {
  using Block = Eigen::Matrix<double, B, B>;
  using Map = Eigen::Map<Block>;
  using ConstMap = Eigen::Map<const Block>;
  constexpr int kSize = B * B;
  const int* outer = upper.outerIndexPtr();
  double* work = work_.data();
  double* l = l_.data();
  for (int k = 0; k < blocks_; ++k) {
    for (int e = row_start_[k]; e < row_start_[k + 1]; ++e) {
      Map(work + static_cast<std::ptrdiff_t>(row_column_[e]) * kSize).setZero();
    }
    // A(:, k): its off-diagonal blocks into the work rows, its diagonal block into d.
    const int off = B * (a_start_[k + 1] - a_start_[k]);
    Block d;
    for (int c = 0; c < B; ++c) {
      const double* column = values + outer[k * B + c];
      for (int g = a_start_[k], at = 0; g < a_start_[k + 1]; ++g, at += B) {
        double* target = work + static_cast<std::ptrdiff_t>(a_row_[g]) * kSize + c * B;
        for (int r = 0; r < B; ++r) target[r] = column[at + r];
      }
      for (int r = 0; r <= c; ++r) d(r, c) = d(c, r) = column[off + r];
    }
    // L(k, j)ᵀ = L(j, j)⁻¹ (A(j, k) − Σ_{i<j} L(j, i) L(k, i)ᵀ), j ascending, each
    // pushing its contribution to the later rows of its column.
    for (int e = row_start_[k]; e < row_start_[k + 1]; ++e) {
      const int j = row_column_[e];
      const Block x = ConstMap(diagonal_inverse_.data() + static_cast<std::ptrdiff_t>(j) * kSize) *
                      ConstMap(work + static_cast<std::ptrdiff_t>(j) * kSize);
      const int own = row_slot_[e];
      for (int s = l_start_[j]; s < own; ++s) {
        Map(work + static_cast<std::ptrdiff_t>(l_row_[s]) * kSize).noalias() -=
            ConstMap(l + static_cast<std::ptrdiff_t>(s) * kSize) * x;
      }
      Map(l + static_cast<std::ptrdiff_t>(own) * kSize) = x.transpose();
      d.noalias() -= x.transpose() * x;
    }
    const Eigen::LLT<Block> llt(d);
    if (llt.info() != Eigen::Success) return false;
    Map(diagonal_inverse_.data() + static_cast<std::ptrdiff_t>(k) * kSize) =
        llt.matrixL().solve(Block::Identity());
  }
  return true;
}

bool BlockSparseCholesky::Factor(const Eigen::SparseMatrix<double>& upper,
                                 const double* values) {
  CHECK(block_ > 0) << "Factor before a successful Analyze";
  return block_ == 6 ? FactorBlocks<6>(upper, values) : FactorBlocks<3>(upper, values);
}

template <int B>
void BlockSparseCholesky::SolveBlocks(double* x) const {
  using Vector = Eigen::Matrix<double, B, 1>;
  using Block = Eigen::Matrix<double, B, B>;
  using VectorMap = Eigen::Map<Vector>;
  using ConstMap = Eigen::Map<const Block>;
  constexpr int kSize = B * B;
  const double* l = l_.data();
  const double* inverse = diagonal_inverse_.data();
  // L y = b, by columns. A block of x still zero when its column is reached gives a zero
  // y there and moves nothing: skipped (a right-hand side that starts sparse, a column
  // of the hybrid core's coupling H_SD, fills in only along its elimination-tree path).
  for (int j = 0; j < blocks_; ++j) {
    if (VectorMap(x + j * B).isZero(0.0)) continue;
    const Vector y = ConstMap(inverse + static_cast<std::ptrdiff_t>(j) * kSize) *
                     VectorMap(x + j * B);
    VectorMap(x + j * B) = y;
    for (int s = l_start_[j]; s < l_start_[j + 1]; ++s) {
      VectorMap(x + l_row_[s] * B).noalias() -= ConstMap(l + static_cast<std::ptrdiff_t>(s) * kSize) * y;
    }
  }
  // Lᵀ x = y, by rows of Lᵀ (L's columns), last first.
  for (int j = blocks_ - 1; j >= 0; --j) {
    Vector y = VectorMap(x + j * B);
    for (int s = l_start_[j]; s < l_start_[j + 1]; ++s) {
      y.noalias() -= ConstMap(l + static_cast<std::ptrdiff_t>(s) * kSize).transpose() *
                     VectorMap(x + l_row_[s] * B);
    }
    VectorMap(x + j * B) =
        ConstMap(inverse + static_cast<std::ptrdiff_t>(j) * kSize).transpose() * y;
  }
}

void BlockSparseCholesky::Solve(const Eigen::MatrixXd& b, Eigen::MatrixXd* x) const {
  CHECK(block_ > 0) << "Solve before a successful Analyze";
  CHECK_EQ(b.rows(), size_);
  *x = b;
  for (int c = 0; c < x->cols(); ++c) {
    if (block_ == 6) {
      SolveBlocks<6>(x->col(c).data());
    } else {
      SolveBlocks<3>(x->col(c).data());
    }
  }
}

}  // namespace csslam
