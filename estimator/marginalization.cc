#include "estimator/marginalization.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <numeric>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Sparse>
#include <glog/logging.h>

#include "estimator/linear/dense_cholesky.h"
#include "estimator/linear/normal_equations.h"
#include "estimator/linear/schur_complement.h"
#include "estimator/linear/sparse_cholesky.h"
#include "estimator/eigenvalue_floor.h"
#include "estimator/factor_linearizer.h"
#include "estimator/marginal_prior_cost.h"
#include "estimator/symmetric_eigen.h"
#include "factors/pose_manifolds.h"

namespace csslam {

Eigen::VectorXd LinearizedMarginal::Value(int i) const {
  int offset = 0;
  for (int b = 0; b < i; ++b) offset += AmbientSize(types[b]);
  return linearization_point.segment(offset, AmbientSize(types[i]));
}

namespace {

// The Gauss-Newton system of some factors over an ordered set of variables.
struct LinearSystem {
  std::vector<Key> keys;          // eliminated first, then kept
  std::vector<int> offsets;       // tangent offset of each key
  int eliminated_dimension = 0;
  Eigen::SparseMatrix<double> hessian;  // full symmetric
  Eigen::VectorXd gradient;
};

Status Linearize(const GraphProblem& problem, const std::vector<FactorId>& factors,
                 const std::vector<Key>& eliminate, const std::vector<Key>& keep,
                 LinearSystem* system) {
  std::unordered_map<Key, int> index;
  int dimension = 0;
  auto add = [&](Key key) -> Status {
    if (!problem.HasVariable(key)) {
      return Status::Error("marginalization: unknown variable " + std::to_string(key));
    }
    if (problem.IsConstant(key)) return Status::Ok();  // fixed: no tangent columns
    if (!index.emplace(key, static_cast<int>(system->keys.size())).second) {
      return Status::Error("marginalization: variable " + std::to_string(key) +
                           " listed twice");
    }
    system->keys.push_back(key);
    system->offsets.push_back(dimension);
    dimension += TangentSize(problem.Type(key));
    return Status::Ok();
  };
  for (const Key key : eliminate) {
    const Status s = add(key);
    if (!s.ok()) return s;
  }
  system->eliminated_dimension = dimension;
  for (const Key key : keep) {
    const Status s = add(key);
    if (!s.ok()) return s;
  }
  system->gradient = Eigen::VectorXd::Zero(dimension);
  // Every entry of each pair's JᵀJ, zeros too: the pattern CHOLMOD analyzes.
  std::vector<Eigen::Triplet<double>> triplets;
  // Prior factors (MarginalPriorCost) as their marginals: JᵀΛJ, no square root.
  const Status status = AddNormalEquations(
      problem, factors,
      [&](Key key) {
        const auto it = index.find(key);
        return it == index.end() ? -1 : system->offsets[it->second];
      },
      &system->gradient,
      [&](int offset_a, int offset_b, const Eigen::MatrixXd& h) {
        for (int r = 0; r < h.rows(); ++r) {
          for (int c = 0; c < h.cols(); ++c) {
            triplets.emplace_back(offset_a + r, offset_b + c, h(r, c));
          }
        }
      });
  if (!status.ok()) return Status::Error("marginalization: " + status.message());
  system->hessian.resize(dimension, dimension);
  system->hessian.setFromTriplets(triplets.begin(), triplets.end());
  return Status::Ok();
}

void FillMarginalHeader(const GraphProblem& problem, const LinearSystem& system,
                        LinearizedMarginal* marginal) {
  const int first_kept = static_cast<int>(
      std::lower_bound(system.offsets.begin(), system.offsets.end(),
                       system.eliminated_dimension) -
      system.offsets.begin());
  SetMarginalHeader(problem, std::vector<Key>(system.keys.begin() + first_kept, system.keys.end()),
                    marginal);
}

// The system of `factors` over [eliminate, keep] and the marginal's keys, types and
// linearization point: the common start of every marginalization.
Status LinearizeForMarginal(const GraphProblem& problem, const std::vector<FactorId>& factors,
                            const std::vector<Key>& eliminate, const std::vector<Key>& keep,
                            LinearSystem* system, LinearizedMarginal* marginal) {
  const Status status = Linearize(problem, factors, eliminate, keep, system);
  if (status.ok()) FillMarginalHeader(problem, *system, marginal);
  return status;
}

}  // namespace

void SetMarginalHeader(const GraphProblem& problem, const std::vector<Key>& keys,
                       LinearizedMarginal* marginal) {
  marginal->keys = keys;
  marginal->types.clear();
  int ambient = 0;
  for (const Key key : marginal->keys) {
    marginal->types.push_back(problem.Type(key));
    ambient += AmbientSize(problem.Type(key));
  }
  marginal->linearization_point.resize(ambient);
  int offset = 0;
  for (const Key key : marginal->keys) {
    const Eigen::VectorXd& value = problem.Value(key);
    marginal->linearization_point.segment(offset, value.size()) = value;
    offset += static_cast<int>(value.size());
  }
}

Status MarginalizeSparse(const GraphProblem& problem, const std::vector<FactorId>& factors,
                         const std::vector<Key>& eliminate, const std::vector<Key>& keep,
                         LinearizedMarginal* marginal) {
  LinearSystem system;
  const Status status = LinearizeForMarginal(problem, factors, eliminate, keep, &system,
                                             marginal);
  if (!status.ok()) return status;
  return SparseSchurComplement(system.hessian, system.gradient, system.eliminated_dimension,
                               &marginal->information, &marginal->gradient);
}

Status MarginalizeThroughCovariance(const GraphProblem& problem,
                                    const std::vector<FactorId>& factors,
                                    const std::vector<Key>& eliminate,
                                    const std::vector<Key>& keep,
                                    LinearizedMarginal* marginal) {
  LinearSystem system;
  const Status status = LinearizeForMarginal(problem, factors, eliminate, keep, &system,
                                             marginal);
  if (!status.ok()) return status;
  return CovarianceSchurComplement(system.hessian, system.gradient,
                                   system.eliminated_dimension, &marginal->information,
                                   &marginal->gradient);
}

Status MarginalizeDense(const GraphProblem& problem, const std::vector<FactorId>& factors,
                        const std::vector<Key>& eliminate, const std::vector<Key>& keep,
                        LinearizedMarginal* marginal) {
  LinearSystem system;
  const Status status = LinearizeForMarginal(problem, factors, eliminate, keep, &system,
                                             marginal);
  if (!status.ok()) return status;
  return DenseSchurComplement(Eigen::MatrixXd(system.hessian), system.gradient,
                              system.eliminated_dimension, &marginal->information,
                              &marginal->gradient);
}

bool IsPositiveSemiDefinite(const Eigen::MatrixXd& information, double relative_tolerance) {
  if (information.rows() != information.cols() || !information.allFinite()) return false;
  if (information.size() == 0) return true;
  const double scale = std::max(information.cwiseAbs().maxCoeff(), 1e-300);
  if ((information - information.transpose()).cwiseAbs().maxCoeff() >
      relative_tolerance * scale) {
    return false;
  }
  // A Cholesky factorization that succeeds proves Λ positive definite, in n³/3 flops
  // against the eigenvalues' 4n³/3 and more (a device checks every dense summary prior).
  Eigen::MatrixXd factor = information;
  if (DenseCholesky().Factor(&factor)) return true;
  SymmetricEigen eig;
  return eig.Compute(information, false) &&
         eig.eigenvalues().minCoeff() >= -relative_tolerance * scale;
}

namespace {

// SquareRootOfMarginal's eigen route: the eigen-decomposition of the scaled
// Λ̃ = SΛS (S = `scale`, diagonal: the Jacobi scaling for a floor, else I), its
// eigenvalues at most the cut dropped and those below `relative_floor` raised to it,
// mapped back by S⁻¹.
bool FlooredSquareRoot(const LinearizedMarginal& marginal, double relative_threshold,
                       double relative_floor, const Eigen::VectorXd& scale,
                       const Eigen::MatrixXd& scaled, Eigen::MatrixXd* sqrt_information,
                       Eigen::VectorXd* offset, LinearizedMarginal* projected) {
  const int n = marginal.TangentDimension();
  SymmetricEigen eig;
  if (!eig.Compute(scaled)) return false;
  const Eigen::VectorXd& values = eig.eigenvalues();
  const double threshold = relative_threshold * std::max(values.maxCoeff(), 0.0);
  int first = 0;  // eigenvalues ascend
  while (first < n && values[first] <= threshold) ++first;
  const int rank = n - first;
  if (rank == 0) return false;
  int floored = 0;  // kept eigenvalues below the floor: first .. first + floored
  while (first + floored < n && values[first + floored] < relative_floor) ++floored;
  const Eigen::VectorXd inverse_scale = scale.cwiseInverse();
  const Eigen::MatrixXd v = eig.eigenvectors().rightCols(rank);
  const Eigen::VectorXd s = values.tail(rank).cwiseMax(relative_floor).cwiseSqrt();
  // R = diag(s) Vₖᵀ S⁻¹, r₀ = diag(s)⁻¹ Vₖᵀ S g: RᵀR = S⁻¹Vₖ diag(s²) VₖᵀS⁻¹ and
  // Rᵀr₀ = S⁻¹VₖVₖᵀS g, g without its part along the dropped directions.
  *sqrt_information = s.asDiagonal() * v.transpose() * inverse_scale.asDiagonal();
  *offset = s.cwiseInverse().asDiagonal() *
            (v.transpose() * scale.cwiseProduct(marginal.gradient));
  if (projected != nullptr) {
    *projected = marginal;
    const Eigen::MatrixXd dropped =
        inverse_scale.asDiagonal() * eig.eigenvectors().leftCols(first);
    const Eigen::MatrixXd raised =
        inverse_scale.asDiagonal() * eig.eigenvectors().middleCols(first, floored);
    const Eigen::VectorXd lift = Eigen::VectorXd::Constant(floored, relative_floor) -
                                 values.segment(first, floored);
    projected->information.noalias() -=
        dropped * values.head(first).asDiagonal() * dropped.transpose();
    projected->information.noalias() += raised * lift.asDiagonal() * raised.transpose();
    projected->information = (0.5 * (projected->information +
                                      projected->information.transpose())).eval();
    projected->gradient.noalias() -=
        dropped * (eig.eigenvectors().leftCols(first).transpose() *
                   scale.cwiseProduct(marginal.gradient));
  }
  return true;
}

}  // namespace

bool SquareRootOfMarginal(const LinearizedMarginal& marginal, double relative_threshold,
                          Eigen::MatrixXd* sqrt_information, Eigen::VectorXd* offset,
                          LinearizedMarginal* projected, double relative_floor) {
  const int n = marginal.TangentDimension();
  if (n == 0) return false;
  CHECK(relative_floor >= 0.0 && std::isfinite(relative_floor))
      << "eigenvalue floor " << relative_floor;
  if (relative_floor > 0.0) {
    // S = diag(Λ)^(-1/2); 1 on a diagonal entry at rounding level (1e-12 of the
    // largest): in a PSD Λ that row is zero up to rounding, and scaling it up would
    // turn the rounding into unit-size noise.
    const double largest = std::max(marginal.information.diagonal().maxCoeff(), 0.0);
    const Eigen::VectorXd scale = marginal.information.diagonal().unaryExpr(
        [&](double d) { return d > 1e-12 * largest ? 1.0 / std::sqrt(d) : 1.0; });
    const Eigen::MatrixXd scaled =
        scale.asDiagonal() * marginal.information * scale.asDiagonal();
    const bool above_floor =
        Eigen::LLT<Eigen::MatrixXd>(scaled -
                                    relative_floor * Eigen::MatrixXd::Identity(n, n))
            .info() == Eigen::Success;
    if (!above_floor) {
      return FlooredSquareRoot(marginal, relative_threshold, relative_floor, scale, scaled,
                               sqrt_information, offset, projected);
    }
    // Every eigenvalue of Λ̃ is at least the floor, so cond(Λ̃) <= n / τ: its Cholesky
    // factor L̃ is a square root of Λ through S, R = L̃ᵀS⁻¹ and r₀ = L̃⁻¹Sg (RᵀR = Λ,
    // Rᵀr₀ = g), whatever Λ's own conditioning (which, in mixed units, could send a
    // matrix the floor has just passed to the cut's eigen route below).
    const Eigen::LLT<Eigen::MatrixXd> llt(scaled);
    if (llt.info() == Eigen::Success) {
      *sqrt_information = Eigen::MatrixXd(llt.matrixU()) * scale.cwiseInverse().asDiagonal();
      *offset = llt.matrixL().solve(scale.cwiseProduct(marginal.gradient));
      if (projected != nullptr) *projected = marginal;  // RᵀR = Λ, Rᵀr₀ = g
      return true;
    }
  }
  // Well conditioned (the estimated reciprocal condition number a hundred times above
  // the cut, so no eigenvalue is near it): nothing to drop, and the Cholesky factor is
  // a square root, R = Lᵀ and r₀ = L⁻¹g (RᵀR = Λ, Rᵀr₀ = g), in n³/3 flops against the
  // eigen-decomposition's ~9n³. Why: that eigen-decomposition of a dense summary prior
  // (470 dimensions on M3500) was most of a device's summary application.
  const Eigen::LLT<Eigen::MatrixXd> llt(marginal.information);
  if (llt.info() == Eigen::Success && llt.rcond() >= 100.0 * relative_threshold) {
    *sqrt_information = llt.matrixU();
    *offset = llt.matrixL().solve(marginal.gradient);
    if (projected != nullptr) *projected = marginal;  // RᵀR = Λ, Rᵀr₀ = g
    return true;
  }
  // Near the cut: the eigen-decomposition of Λ itself (S = I, no floor).
  return FlooredSquareRoot(marginal, relative_threshold, 0.0, Eigen::VectorXd::Ones(n),
                           marginal.information, sqrt_information, offset, projected);
}

ceres::CostFunction* MakeMarginalCost(const LinearizedMarginal& marginal,
                                      double relative_threshold,
                                      LinearizedMarginal* projected, double relative_floor,
                                      FloorScope scope) {
  CHECK(relative_floor >= 0.0 && std::isfinite(relative_floor))
      << "eigenvalue floor " << relative_floor;
  LinearizedMarginal held;
  double constant = 0.0;
  if (relative_floor > 0.0 && scope == FloorScope::kAllDirections) {
    // Λ', g and c = ½‖r₀‖² from the eigenpairs below the floor only: R is not needed
    // here.
    if (marginal.TangentDimension() == 0 ||
        !FloorMarginalOnAllDirections(marginal, relative_floor, &held, &constant)) {
      return nullptr;
    }
  } else {
    Eigen::MatrixXd r;
    Eigen::VectorXd r0;
    if (!SquareRootOfMarginal(marginal, relative_threshold, &r, &r0, &held, relative_floor)) {
      return nullptr;
    }
    constant = 0.5 * r0.squaredNorm();
  }
  if (!std::isfinite(constant) || !held.information.allFinite() ||
      !held.gradient.allFinite()) {
    // Finite entries whose square root overflows (a hostile or corrupt summary): no
    // usable prior, rather than a factor no solve can evaluate.
    LOG(WARNING) << "prior dropped: its square root is not finite";
    return nullptr;
  }
  if (projected != nullptr) *projected = held;
  return new MarginalPriorCost(std::move(held), constant);
}

}  // namespace csslam
