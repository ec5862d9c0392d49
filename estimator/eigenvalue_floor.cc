#include "estimator/eigenvalue_floor.h"

#include <algorithm>
#include <cmath>
#include <utility>
#include <vector>

#include "estimator/linear/dense_cholesky.h"
#include "estimator/symmetric_eigen.h"

namespace csslam {
namespace {

// Λ on the coordinates I it informs (a diagonal entry above 1e-12 of the largest),
// Jacobi-scaled: `scaled` = S Λ_II S with S = diag(`scale`) = diag(Λ_II)^(-1/2).
struct InformedBlock {
  std::vector<int> informed;  ///< I, ascending
  Eigen::VectorXd scale;      ///< S's diagonal, one per entry of I
  Eigen::MatrixXd scaled;     ///< S Λ_II S
};

// False (and `block` untouched) when nothing is informed. `information` is square.
bool ScaleInformedBlock(const Eigen::MatrixXd& information, InformedBlock* block) {
  const int n = static_cast<int>(information.rows());
  const Eigen::VectorXd diagonal = information.diagonal();
  const double largest = n == 0 ? 0.0 : std::max(diagonal.maxCoeff(), 0.0);
  std::vector<int> informed;
  for (int i = 0; i < n; ++i) {
    if (diagonal[i] > 1e-12 * largest) informed.push_back(i);
  }
  const int m = static_cast<int>(informed.size());
  if (m == 0) return false;
  Eigen::VectorXd scale(m);
  for (int a = 0; a < m; ++a) scale[a] = 1.0 / std::sqrt(diagonal[informed[a]]);
  Eigen::MatrixXd scaled(m, m);
  for (int b = 0; b < m; ++b) {
    for (int a = 0; a < m; ++a) {
      scaled(a, b) = scale[a] * information(informed[a], informed[b]) * scale[b];
    }
  }
  block->informed = std::move(informed);
  block->scale = std::move(scale);
  block->scaled = std::move(scaled);
  return true;
}

// ½ (Sg)ᵀ Ã⁻¹ (Sg) for a scaled block Ã with every eigenvalue at least the floor τ > 0
// (cond(Ã) <= m / τ, so its Cholesky factor is accurate); false when it has none.
bool HalfInverseQuadratic(const Eigen::MatrixXd& scaled_block,
                          const Eigen::VectorXd& scaled_gradient, double* constant) {
  Eigen::MatrixXd factor = scaled_block;
  DenseCholesky cholesky;
  if (!cholesky.Factor(&factor)) return false;
  *constant = 0.5 * cholesky.matrixL().solve(scaled_gradient).squaredNorm();
  return std::isfinite(*constant);
}

// Whether every eigenvalue of the scaled block is above τ: Λ̃ − τI has a Cholesky
// factor. Both factors here are LAPACK's (DenseCholesky). Why not Eigen's LLT: built
// for a portable x86-64 it took about twice as long, and these factors come with every
// floor of a device's condensed prior (up to 600 dimensions, inside its step) and of
// its dense summary prior (1,800; bench/RESULTS.md, "Right in 3D, seventh round").
bool AboveFloor(const Eigen::MatrixXd& scaled, double relative_floor) {
  Eigen::MatrixXd shifted = scaled;
  shifted.diagonal().array() -= relative_floor;
  return DenseCholesky().Factor(&shifted);
}

}  // namespace

bool FloorMarginalOnAllDirections(const LinearizedMarginal& marginal, double relative_floor,
                                  LinearizedMarginal* floored, double* constant) {
  const Eigen::MatrixXd& information = marginal.information;
  const int n = marginal.TangentDimension();
  if (!(relative_floor > 0.0) || !std::isfinite(relative_floor) || n == 0 ||
      information.rows() != n || information.cols() != n || !information.allFinite() ||
      !marginal.gradient.allFinite()) {
    return false;
  }
  InformedBlock block;
  if (!ScaleInformedBlock(information, &block)) return false;
  const std::vector<int>& informed = block.informed;
  const Eigen::VectorXd& scale = block.scale;
  const Eigen::MatrixXd& scaled = block.scaled;
  const int m = static_cast<int>(informed.size());
  Eigen::VectorXd scaled_gradient(m);
  for (int a = 0; a < m; ++a) scaled_gradient[a] = scale[a] * marginal.gradient[informed[a]];
  if (m == n) {
    // Λ̃ − τI positive definite: every eigenvalue is at least τ already.
    if (AboveFloor(scaled, relative_floor)) {
      double c = 0.0;
      if (constant != nullptr && !HalfInverseQuadratic(scaled, scaled_gradient, &c)) {
        return false;
      }
      *floored = marginal;
      if (constant != nullptr) *constant = c;
      return true;
    }
  }
  SymmetricEigen eig;
  if (!eig.ComputeBelow(scaled, relative_floor)) return false;
  // S⁻¹ V diag(τ − λ) Vᵀ S⁻¹ on I.
  const Eigen::MatrixXd raised = scale.cwiseInverse().asDiagonal() * eig.eigenvectors();
  const Eigen::VectorXd lift =
      (relative_floor - eig.eigenvalues().array()).matrix();
  const Eigen::MatrixXd update = raised * lift.asDiagonal() * raised.transpose();
  double c = 0.0;
  if (constant != nullptr) {
    // The floored block in scaled units, Λ̃_II + V diag(τ − λ) Vᵀ: every eigenvalue >= τ.
    const Eigen::MatrixXd& v = eig.eigenvectors();
    Eigen::MatrixXd scaled_floored = scaled;
    scaled_floored.noalias() += v * lift.asDiagonal() * v.transpose();
    if (!HalfInverseQuadratic(scaled_floored, scaled_gradient, &c)) return false;
  }
  LinearizedMarginal result = marginal;
  result.information.setZero();
  result.gradient.setZero();
  for (int b = 0; b < m; ++b) {
    result.gradient[informed[b]] = marginal.gradient[informed[b]];
    for (int a = 0; a < m; ++a) {
      const double sum = information(informed[a], informed[b]) + update(a, b);
      const double transposed = information(informed[b], informed[a]) + update(b, a);
      result.information(informed[a], informed[b]) = 0.5 * (sum + transposed);
    }
  }
  *floored = std::move(result);
  if (constant != nullptr) *constant = c;
  return true;
}

}  // namespace csslam
