#include "estimator/linear/schur_complement.h"

#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "estimator/symmetric_eigen.h"

namespace csslam {

Status SparseSchurComplement(const Eigen::SparseMatrix<double>& hessian,
                             const Eigen::VectorXd& gradient, int eliminated,
                             Eigen::MatrixXd* information, Eigen::VectorXd* reduced_gradient) {
  const int n = static_cast<int>(hessian.rows());
  const int ne = eliminated;
  const int nk = n - ne;
  if (ne == 0) {
    *information = Eigen::MatrixXd(hessian);
    *reduced_gradient = gradient;
    return Status::Ok();
  }
  Eigen::SparseMatrix<double> upper = hessian.triangularView<Eigen::Upper>();
  if (nk > 0) {
    const double shift = 1.0 + hessian.diagonal().tail(nk).cwiseAbs().maxCoeff();
    for (int i = ne; i < n; ++i) upper.coeffRef(i, i) += shift;
  }
  // Ordering: AMD on the eliminated block, then the kept variables in their order,
  // kept last (no postorder) so that L₂₁ holds the kept rows.
  SparseCholeskyOptions options;
  options.ordering = SparseCholeskyOptions::Ordering::kGiven;
  options.postorder = false;
  options.simplicial = true;
  options.final_ll = true;
  SparseCholesky cholesky(options);
  // The eliminated block ordered by constrained AMD over the whole system (the kept
  // block constrained last), so that its order knows which variables the kept ones
  // touch: AMD on H_ee alone left fill in the kept rows, whose length every column of
  // L₂₁ and the products below pay (issue 25). The kept variables then follow in
  // their own order.
  std::vector<int> permutation(n);
  {
    upper.makeCompressed();
    std::vector<int> constraints(n, 0);
    std::fill(constraints.begin() + ne, constraints.end(), 1);
    std::vector<int> constrained(n);
    if (!cholesky.ConstrainedAmdOrdering(n, upper.outerIndexPtr(), upper.innerIndexPtr(),
                                         constraints.data(), constrained.data())) {
      return Status::Error("marginalization: CAMD ordering failed");
    }
    int at = 0;
    for (const int i : constrained) {
      if (i < ne) permutation[at++] = i;
    }
    if (at != ne) return Status::Error("marginalization: CAMD ordering is not a permutation");
    std::iota(permutation.begin() + ne, permutation.end(), ne);
  }
  if (!cholesky.Analyze({&upper}, permutation.data())) {
    return Status::Error("marginalization: analysis failed");
  }
  const SparseCholesky::Outcome outcome = cholesky.Factor({&upper});
  if (outcome == SparseCholesky::Outcome::kNotPositiveDefinite) {
    return Status::Error(
        "marginalization: the eliminated variables are not determined by their factors "
        "(H_ee not positive definite at column " +
        std::to_string(cholesky.failed_column()) + ")");
  }
  if (outcome != SparseCholesky::Outcome::kOk) {
    return Status::Error("marginalization: CHOLMOD factorization failed");
  }
  const SparseCholesky::Columns l = cholesky.LowerColumns();
  // y = L⁻¹ P b over the eliminated columns, then the kept rows' remainder
  // b_k − L₂₁ y₁ (= g); and L₂₁ rows to form H_kk − L₂₁ L₂₁ᵀ (= Λ). Working from L₂₁
  // rather than L₂₂ keeps the shift above out of the result.
  Eigen::VectorXd pb(n);
  for (int i = 0; i < n; ++i) pb[i] = gradient[permutation[i]];
  Eigen::MatrixXd lower = Eigen::MatrixXd::Zero(nk, nk);
  std::vector<int> kept(nk);
  std::iota(kept.begin(), kept.end(), 0);
  AccumulateSchurTerms(l, ne, kept.data(), &pb, &lower);
  *reduced_gradient = pb.tail(nk);
  *information = Eigen::MatrixXd(hessian.bottomRightCorner(nk, nk));
  for (int c = 0; c < nk; ++c) {
    for (int r = c; r < nk; ++r) {
      (*information)(r, c) -= lower(r, c);
      if (r != c) (*information)(c, r) -= lower(r, c);
    }
  }
  return Status::Ok();
}

void AccumulateSchurTerms(const SparseCholesky::Columns& l, int eliminated, const int* kept,
                          Eigen::VectorXd* permuted_gradient, Eigen::MatrixXd* lower) {
  // L₂₁L₂₁ᵀ accumulated column by column of L₂₁ into a dense lower triangle: each
  // eliminated column adds the outer product of its few kept entries. Why not Eigen's
  // sparse product: the same flops, but its sorted merges and allocations were the
  // largest single cost of the server's cycle (bench/RESULTS.md, issue 25).
  Eigen::VectorXd& pb = *permuted_gradient;
  std::vector<int> kept_rows;
  std::vector<double> kept_values;
  for (int j = 0; j < eliminated; ++j) {
    pb[j] /= l.values[l.starts[j]];
    kept_rows.clear();
    kept_values.clear();
    for (int k = l.starts[j] + 1; k < l.starts[j] + l.counts[j]; ++k) {
      pb[l.rows[k]] -= l.values[k] * pb[j];
      if (l.rows[k] >= eliminated && kept[l.rows[k] - eliminated] >= 0) {
        kept_rows.push_back(kept[l.rows[k] - eliminated]);
        kept_values.push_back(l.values[k]);
      }
    }
    const int m = static_cast<int>(kept_rows.size());
    for (int a = 0; a < m; ++a) {
      for (int b = 0; b < m; ++b) {
        if (kept_rows[a] >= kept_rows[b]) {
          (*lower)(kept_rows[a], kept_rows[b]) += kept_values[a] * kept_values[b];
        }
      }
    }
  }
}

Status CovarianceSchurComplement(const Eigen::SparseMatrix<double>& hessian,
                                 const Eigen::VectorXd& gradient, int eliminated,
                                 Eigen::MatrixXd* information,
                                 Eigen::VectorXd* reduced_gradient) {
  const int n = static_cast<int>(hessian.rows());
  const int ne = eliminated;
  const int nk = n - ne;
  if (nk == 0) {
    // Nothing kept (e.g. only constant variables): the marginal is empty, and Eigen's
    // eigensolver must not see a 0x0 matrix.
    information->resize(0, 0);
    reduced_gradient->resize(0);
    return Status::Ok();
  }
  Eigen::SparseMatrix<double> upper = hessian.triangularView<Eigen::Upper>();
  // An eliminated variable the factors leave partly free (a pose the history sees
  // through one landmark only) has infinite variance in those directions and no
  // coupling to the kept ones through them; rounding can hide the singularity from
  // the factorization. A tiny damping of the eliminated block keeps H definite and
  // changes the marginal by O(1e-10) relative.
  if (ne > 0) {
    const double damping = 1e-10 * upper.diagonal().head(ne).cwiseAbs().maxCoeff();
    for (int i = 0; i < ne; ++i) upper.coeffRef(i, i) += damping;
  }
  upper.makeCompressed();
  SparseCholeskyOptions options;
  options.ordering = SparseCholeskyOptions::Ordering::kAutomatic;
  SparseCholesky cholesky(options);
  if (!cholesky.Analyze({&upper})) return Status::Error("marginalization: analysis failed");
  if (cholesky.Factor({&upper}) != SparseCholesky::Outcome::kOk) {
    return Status::Error("marginalization: the system is not positive definite");
  }
  // Right-hand sides: b, then the unit vectors of the kept tangent coordinates.
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(n, 1 + nk);
  rhs.col(0) = gradient;
  for (int i = 0; i < nk; ++i) rhs(ne + i, 1 + i) = 1.0;
  Eigen::MatrixXd solution;
  cholesky.Solve(rhs, &solution);
  const Eigen::MatrixXd sigma = solution.block(ne, 1, nk, nk);
  const Eigen::VectorXd h_inv_b = solution.col(0).tail(nk);
  // Σ of strongly correlated variables (neighbouring poses) is nearly singular, and
  // rounding can leave it a hair indefinite: invert on its eigenvalues, floored at a
  // relative 1e-12, which keeps the (real) stiff directions stiff and finite.
  SymmetricEigen eig;
  if (!eig.Compute(0.5 * (sigma + sigma.transpose()))) {
    return Status::Error("marginalization: marginal covariance is not finite");
  }
  const double largest = eig.eigenvalues().maxCoeff();
  if (!(largest > 0.0) || !std::isfinite(largest)) {
    return Status::Error("marginalization: marginal covariance is not positive definite");
  }
  const Eigen::VectorXd floored = eig.eigenvalues().cwiseMax(1e-12 * largest);
  *information = eig.eigenvectors() * floored.cwiseInverse().asDiagonal() *
                 eig.eigenvectors().transpose();
  *information = (0.5 * (*information + information->transpose())).eval();
  *reduced_gradient = *information * h_inv_b;
  return Status::Ok();
}


Status DenseSchurComplement(const Eigen::MatrixXd& hessian, const Eigen::VectorXd& gradient,
                            int eliminated, Eigen::MatrixXd* information,
                            Eigen::VectorXd* reduced_gradient) {
  const int ne = eliminated;
  const int nk = static_cast<int>(hessian.rows()) - ne;
  if (ne == 0) {
    *information = hessian;
    *reduced_gradient = gradient;
    return Status::Ok();
  }
  Eigen::LLT<Eigen::MatrixXd> llt(hessian.topLeftCorner(ne, ne));
  if (llt.info() != Eigen::Success) {
    return Status::Error(
        "marginalization: the eliminated variables are not determined by their factors");
  }
  const Eigen::MatrixXd x = llt.solve(hessian.topRightCorner(ne, nk));
  *information = hessian.bottomRightCorner(nk, nk) - hessian.bottomLeftCorner(nk, ne) * x;
  *information = (0.5 * (*information + information->transpose())).eval();
  *reduced_gradient = gradient.tail(nk) - x.transpose() * gradient.head(ne);
  return Status::Ok();
}

Eigen::MatrixXd SchurUpdate(SparseCholesky& a, const Eigen::MatrixXd& coupling) {
  return coupling.transpose() * a.Solve(coupling);
}

void SubtractSchurUpdate(const Eigen::SparseMatrix<double>& coupling,
                         const std::vector<int>& columns, const Eigen::MatrixXd& solved,
                         Eigen::MatrixXd* lower) {
  if (columns.empty()) return;
  const Eigen::MatrixXd update = coupling.transpose() * solved;
  const int m = static_cast<int>(columns.size());
  for (int b = 0; b < m; ++b) {
    for (int i = b; i < m; ++i) (*lower)(columns[i], columns[b]) -= update(i, b);
  }
}

Eigen::MatrixXd TrailingFactorProduct(const Eigen::MatrixXd& trailing) {
  // L Lᵀ as a triangular rank update (half a general product's flops), mirrored.
  const Eigen::MatrixXd l = trailing.triangularView<Eigen::Lower>();
  Eigen::MatrixXd product = Eigen::MatrixXd::Zero(l.rows(), l.rows());
  product.selfadjointView<Eigen::Lower>().rankUpdate(l);
  return product.selfadjointView<Eigen::Lower>();
}

}  // namespace csslam
