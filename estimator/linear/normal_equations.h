#ifndef CSSLAM_ESTIMATOR_LINEAR_NORMAL_EQUATIONS_H_
#define CSSLAM_ESTIMATOR_LINEAR_NORMAL_EQUATIONS_H_

#include <functional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "base/status.h"
#include "estimator/factor_linearizer.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "estimator/marginal_prior_cost.h"

namespace csslam {

// The Gauss-Newton normal equations of some factors of a GraphProblem plus
// LinearizedMarginal priors, in the tangent coordinates the caller lays out
// (docs/marginalization.md §1 and §8):
//   H = Σ_z J_zᵀJ_z + Σ_p J_pᵀΛ_pJ_p,   b = Σ_z J_zᵀr_z + Σ_p J_pᵀ(Λ_pδ_p + g_p),
// J_z a factor's tangent Jacobian (FactorLinearizer), δ_p = x ⊟ x̄_p and J_p = ∂δ_p/∂ε
// (I at the prior's own point). The caller owns H's storage (triplets, a dense block,
// a kept pattern's slots) and gets each term block by block; the gradient goes into a
// vector indexed like H. The server's marginalization, the device's core and the
// device's window solver (its prior) take their terms from here; the two
// Levenberg-Marquardt solvers (KeptSystemSolver, WindowSolver) add their factors' terms
// into their kept patterns themselves (bench/RESULTS.md, issue 22, "Round 3").

// A variable's tangent offset in the caller's system, or -1 to hold it fixed.
using TangentPlacement = std::function<int(Key)>;

// Adds each factor's Jᵀr into *gradient and hands every ordered pair of its placed
// tangent Jacobian blocks to add_pair(row, col, J_row, J_col) (H += J_rowᵀJ_col at
// row, col: both triangles). `jacobians` (optional) gets each factor's blocks, in
// order. Fails naming the first factor that cannot be evaluated at the problem's
// values or whose residual is not finite.
template <typename AddPair>
Status AddFactorNormalEquations(const GraphProblem& problem,
                                const std::vector<FactorId>& factors,
                                const TangentPlacement& placement, Eigen::VectorXd* gradient,
                                AddPair add_pair,
                                std::vector<FactorLinearizer::Blocks>* jacobians = nullptr) {
  const FactorLinearizer linearizer;
  Eigen::VectorXd residual;
  FactorLinearizer::Blocks blocks;  // tangent Jacobians
  for (const FactorId id : factors) {
    if (!linearizer.Linearize(problem, id, placement, &residual, &blocks)) {
      return Status::Error("factor " + std::to_string(id) +
                           " cannot be evaluated at the current values");
    }
    for (const auto& [row, ja] : blocks) {
      gradient->segment(row, ja.cols()) += ja.transpose() * residual;
      for (const auto& [col, jb] : blocks) add_pair(row, col, ja, jb);
    }
    if (jacobians != nullptr) jacobians->push_back(blocks);
  }
  return Status::Ok();
}

// A prior factor's terms (a MarginalPriorCost over `keys`, at the problem's values):
// Jᵀ(Λδ + g) into *gradient, and add(row, col, J_iᵀΛ_ijJ_j) for every ordered pair of
// placed blocks (both triangles). PriorTerm's arithmetic: no square root.
void AddPriorFactorNormalEquations(
    const MarginalPriorCost& prior, const GraphProblem& problem,
    const TangentPlacement& placement, Eigen::VectorXd* gradient,
    const std::function<void(int, int, const Eigen::MatrixXd&)>& add);

// The normal equations of `factors`, prior factors (MarginalPriorCost) among them:
// each factor's Jᵀr into *gradient and add(row, col, J_rowᵀJ_col) for every ordered
// pair of its placed blocks; a prior factor's Jᵀ(Λδ + g) and J_iᵀΛ_ijJ_j
// (AddPriorFactorNormalEquations) from its marginal as it is. Fails as
// AddFactorNormalEquations. The marginalizations' one assembly; the device's core
// (core_condensation.cc) still calls AddFactorNormalEquations with its edges alone.
template <typename AddBlock>
Status AddNormalEquations(const GraphProblem& problem, const std::vector<FactorId>& factors,
                          const TangentPlacement& placement, Eigen::VectorXd* gradient,
                          AddBlock add) {
  std::vector<FactorId> others;
  for (const FactorId id : factors) {
    const MarginalPriorCost* prior = AsMarginalPrior(problem.CostFunction(id));
    if (prior == nullptr) {
      others.push_back(id);
      continue;
    }
    if (!others.empty()) {
      const Status status = AddFactorNormalEquations(
          problem, others, placement, gradient,
          [&](int row, int col, const FactorLinearizer::RowMatrix& ja,
              const FactorLinearizer::RowMatrix& jb) {
            add(row, col, Eigen::MatrixXd(ja.transpose() * jb));
          });
      if (!status.ok()) return status;
      others.clear();
    }
    AddPriorFactorNormalEquations(*prior, problem, placement, gradient,
                                  [&](int row, int col, const Eigen::MatrixXd& block) {
                                    add(row, col, block);
                                  });
  }
  if (others.empty()) return Status::Ok();
  return AddFactorNormalEquations(problem, others, placement, gradient,
                                  [&](int row, int col, const FactorLinearizer::RowMatrix& ja,
                                      const FactorLinearizer::RowMatrix& jb) {
                                    add(row, col, Eigen::MatrixXd(ja.transpose() * jb));
                                  });
}

// b += Σ_z J̄_zᵀ r_z: each factor's residual at the problem's values through the
// tangent Jacobians `jacobians` kept from an earlier point (AddFactorNormalEquations'
// `jacobians`, for the same factors in the same order). Fails as
// AddFactorNormalEquations.
Status AddFactorGradients(const GraphProblem& problem, const std::vector<FactorId>& factors,
                          const std::vector<FactorLinearizer::Blocks>& jacobians,
                          Eigen::VectorXd* gradient);

// A prior at its own linearization point (δ = 0, J = I): g into *gradient at the
// placed blocks.
void AddPriorGradient(const LinearizedMarginal& prior, const TangentPlacement& placement,
                      Eigen::VectorXd* gradient);

// ... and Λ: add(row, col, Λ_ij) for every pair of placed blocks i (rows), j (columns),
// i outer.
template <typename AddBlock>
void AddPriorInformation(const LinearizedMarginal& prior, const TangentPlacement& placement,
                         AddBlock add) {
  std::vector<int> offsets;  // per block; -1 fixed
  for (const Key key : prior.keys) offsets.push_back(placement(key));
  int a = 0;
  for (size_t i = 0; i < prior.keys.size(); ++i) {
    const int ni = TangentSize(prior.types[i]);
    if (offsets[i] >= 0) {
      int c = 0;
      for (size_t j = 0; j < prior.keys.size(); ++j) {
        const int nj = TangentSize(prior.types[j]);
        if (offsets[j] >= 0) add(offsets[i], offsets[j], prior.information.block(a, c, ni, nj));
        c += nj;
      }
    }
    a += ni;
  }
}

// A prior away from its point, as an iterative solver evaluates it at the values x of
// every iteration: δ = x ⊟ x̄ per block, the pull Λδ + g (the cost's gradient in δ),
// the cost ½δᵀΛδ + gᵀδ, and (linearize) each block's tangent Jacobian
// J_i = ∂δ_i/∂ε_i = MinusJacobian(x_i, x̄_i)·PlusJacobian(x_i), the Jacobian of the
// Minus map at the actual x (docs/marginalization.md §2). The gradient is then
// Σ_j J_jᵀ pull_j (AddGradient) and the curvature J_iᵀΛ_ijJ_j (Curvature).
class PriorTerm {
 public:
  // A block's PlusJacobian (ambient x tangent, SE(3): 7 x 6) and its tangent Jacobian.
  using PlusJacobian =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, 7, 6>;
  using Jacobian = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, 7, 7>;
  using Block = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 7, 7>;

  // Evaluates `prior` (kept by reference until the next Evaluate) at the values of its
  // keys in `problem`; returns the cost. With `linearize`, the Jacobians of the blocks
  // whose plus_jacobian(i) is not null (the others: held fixed).
  double Evaluate(const LinearizedMarginal& prior, const GraphProblem& problem,
                  const std::function<const PlusJacobian*(int)>& plus_jacobian,
                  bool linearize);

  // Λδ + g.
  const Eigen::VectorXd& pull() const { return pull_; }
  // Block i's tangent offset in δ.
  int offset(int i) const { return offset_[i]; }
  // dst += J_jᵀ pull_j (dst: block j's tangent segment of the caller's gradient).
  template <typename Destination>
  void AddGradient(int j, Destination&& dst) const {
    dst.noalias() += jacobian_[j].transpose() * pull_.segment(offset_[j], jacobian_[j].rows());
  }
  // J_iᵀ Λ_ij J_j.
  Block Curvature(int i, int j) const {
    return jacobian_[i].transpose() *
           prior_->information.block(offset_[i], offset_[j], jacobian_[i].rows(),
                                     jacobian_[j].rows()) *
           jacobian_[j];
  }

 private:
  const LinearizedMarginal* prior_ = nullptr;
  Eigen::VectorXd delta_;
  Eigen::VectorXd pull_;
  std::vector<Jacobian> jacobian_;
  std::vector<int> offset_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_NORMAL_EQUATIONS_H_
