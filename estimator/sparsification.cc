#include "estimator/sparsification.h"

#include <cmath>
#include <limits>

#include <Eigen/Cholesky>
#include <Eigen/LU>

namespace csslam {
namespace {

struct Blocks {
  std::vector<int> tangent_offset, tangent_size, ambient_offset, ambient_size;
};

Blocks BlockLayout(const LinearizedMarginal& m) {
  Blocks b;
  int t = 0, a = 0;
  for (const VariableType type : m.types) {
    b.tangent_offset.push_back(t);
    b.tangent_size.push_back(TangentSize(type));
    b.ambient_offset.push_back(a);
    b.ambient_size.push_back(AmbientSize(type));
    t += TangentSize(type);
    a += AmbientSize(type);
  }
  return b;
}

// A piece over blocks `ids` of `m` with information `info` and gradient `gradient`.
LinearizedMarginal Piece(const LinearizedMarginal& m, const Blocks& b,
                         const std::vector<int>& ids, const Eigen::MatrixXd& info,
                         const Eigen::VectorXd& gradient) {
  LinearizedMarginal piece;
  int ambient = 0;
  for (const int i : ids) ambient += b.ambient_size[i];
  piece.linearization_point.resize(ambient);
  int offset = 0;
  for (const int i : ids) {
    piece.keys.push_back(m.keys[i]);
    piece.types.push_back(m.types[i]);
    piece.linearization_point.segment(offset, b.ambient_size[i]) =
        m.linearization_point.segment(b.ambient_offset[i], b.ambient_size[i]);
    offset += b.ambient_size[i];
  }
  piece.information = 0.5 * (info + info.transpose());
  piece.gradient = gradient;
  return piece;
}

Eigen::MatrixXd Inverse(const Eigen::MatrixXd& m) {
  return m.ldlt().solve(Eigen::MatrixXd::Identity(m.rows(), m.cols()));
}

}  // namespace

Status Sparsify(const LinearizedMarginal& m, SparsificationMethod method,
                const SparsificationOptions& options,
                std::vector<LinearizedMarginal>* pieces, SparsificationSummary* summary) {
  pieces->clear();
  SparsificationSummary local;
  if (summary == nullptr) summary = &local;
  *summary = SparsificationSummary();
  const int num_blocks = static_cast<int>(m.keys.size());
  if (num_blocks == 0) return Status::Ok();
  const int n = m.TangentDimension();
  if (m.information.rows() != n || m.information.cols() != n) {
    return Status::Error("sparsification: information does not match the gradient");
  }
  if (m.types.size() != m.keys.size()) {
    return Status::Error("sparsification: keys and types differ in number");
  }
  const Blocks b = BlockLayout(m);
  if (b.tangent_offset.back() + b.tangent_size.back() != n ||
      b.ambient_offset.back() + b.ambient_size.back() != m.linearization_point.size()) {
    return Status::Error("sparsification: sizes do not match the variables");
  }
  if (!m.information.allFinite() || !m.gradient.allFinite()) {
    return Status::Error("sparsification: non-finite marginal");
  }
  const double scale = m.information.diagonal().cwiseAbs().maxCoeff();
  if (!(scale > 0.0)) return Status::Ok();  // no information: nothing to send
  // Σ = (Λ + εI)⁻¹: a dense inverse of the boundary only, never of the history.
  const Eigen::MatrixXd regularized =
      m.information + options.relative_regularization * scale *
                          Eigen::MatrixXd::Identity(n, n);
  Eigen::LLT<Eigen::MatrixXd> llt(regularized);
  if (llt.info() != Eigen::Success) {
    return Status::Error("sparsification: the marginal information is not positive "
                         "semi-definite");
  }
  const Eigen::MatrixXd sigma = llt.solve(Eigen::MatrixXd::Identity(n, n));
  auto block = [&](int i, int j) {
    return sigma.block(b.tangent_offset[i], b.tangent_offset[j], b.tangent_size[i],
                       b.tangent_size[j]);
  };
  auto g = [&](int i) { return m.gradient.segment(b.tangent_offset[i], b.tangent_size[i]); };

  if (method == SparsificationMethod::kGlobalPriors) {
    for (int i = 0; i < num_blocks; ++i) {
      pieces->push_back(Piece(m, b, {i}, Inverse(block(i, i)), g(i)));
    }
    return Status::Ok();
  }

  // Chow-Liu: Prim's maximum spanning tree on the Gaussian mutual information
  //   I(i; j) = ½ log(det Σ_ii det Σ_jj / det Σ_{ij}).
  // Log-determinants from Cholesky factors: sums of logs, no over- or underflow.
  auto log_det = [](const Eigen::MatrixXd& a) {
    Eigen::LLT<Eigen::MatrixXd> llt(a);
    if (llt.info() != Eigen::Success) return std::numeric_limits<double>::quiet_NaN();
    return 2.0 * llt.matrixLLT().diagonal().array().log().sum();
  };
  std::vector<double> block_log_det(num_blocks);
  for (int i = 0; i < num_blocks; ++i) block_log_det[i] = log_det(block(i, i));
  auto mutual_information = [&](int i, int j) {
    const int si = b.tangent_size[i], sj = b.tangent_size[j];
    Eigen::MatrixXd joint(si + sj, si + sj);
    joint << block(i, i), block(i, j), block(j, i), block(j, j);
    const double mi = 0.5 * (block_log_det[i] + block_log_det[j] - log_det(joint));
    return std::isfinite(mi) ? mi : 0.0;  // degenerate pairs carry no usable MI
  };
  std::vector<bool> in_tree(num_blocks, false);
  std::vector<double> best(num_blocks, -std::numeric_limits<double>::infinity());
  std::vector<int> parent(num_blocks, -1);
  std::vector<int> order;  // insertion order: parents before children
  summary->root = 0;
  best[0] = 0.0;
  for (int iteration = 0; iteration < num_blocks; ++iteration) {
    int next = -1;
    for (int i = 0; i < num_blocks; ++i) {
      if (!in_tree[i] && (next < 0 || best[i] > best[next])) next = i;
    }
    in_tree[next] = true;
    order.push_back(next);
    if (parent[next] >= 0) summary->tree_edges.emplace_back(parent[next], next);
    for (int i = 0; i < num_blocks; ++i) {
      if (in_tree[i]) continue;
      const double mi = mutual_information(next, i);
      if (parent[i] < 0 || mi > best[i]) {  // every block gets a parent
        best[i] = mi;
        parent[i] = next;
      }
    }
  }
  // Per child c of parent p: x_c | x_p ~ N(A x_p, S), A = Σ_cp Σ_pp⁻¹,
  // S = Σ_cc − A Σ_pc; its information on (p, c) is [−A I]ᵀ S⁻¹ [−A I]. Linear terms
  // [−Aᵀw_c; w_c] (in that piece's range) chosen leaves-first so that they add to g.
  std::vector<Eigen::MatrixXd> a(num_blocks), s_inv(num_blocks);
  std::vector<Eigen::VectorXd> w(num_blocks);
  for (int i = 0; i < num_blocks; ++i) w[i] = g(i);
  for (int k = num_blocks - 1; k >= 1; --k) {
    const int c = order[k], p = parent[c];
    a[c] = block(c, p) * Inverse(block(p, p));
    s_inv[c] = Inverse(block(c, c) - a[c] * block(p, c));
    w[p] += a[c].transpose() * w[c];
  }
  const int root = order[0];
  pieces->push_back(Piece(m, b, {root}, Inverse(block(root, root)), w[root]));
  for (int k = 1; k < num_blocks; ++k) {
    const int c = order[k], p = parent[c];
    const int sp = b.tangent_size[p], sc = b.tangent_size[c];
    Eigen::MatrixXd j(sc, sp + sc);
    j << -a[c], Eigen::MatrixXd::Identity(sc, sc);
    Eigen::VectorXd gradient(sp + sc);
    gradient << -a[c].transpose() * w[c], w[c];
    pieces->push_back(Piece(m, b, {p, c}, j.transpose() * s_inv[c] * j, gradient));
  }
  return Status::Ok();
}

}  // namespace csslam
