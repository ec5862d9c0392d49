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
#include "estimator/linear/prior_term.h"

namespace csslam {

// The Gauss-Newton normal equations of some factors of a GraphProblem plus
// LinearizedMarginal priors, in the tangent coordinates the caller lays out
// (docs/marginalization.md §1 and §8):
//   H = Σ_z J_zᵀJ_z + Σ_p J_pᵀΛ_pJ_p,   b = Σ_z J_zᵀr_z + Σ_p J_pᵀ(Λ_pδ_p + g_p),
// J_z a factor's tangent Jacobian (FactorLinearizer), δ_p = x ⊟ x̄_p and J_p = ∂δ_p/∂ε
// (I at the prior's own point). The caller owns H's storage (triplets, a dense block,
// a kept pattern's slots) and gets each term block by block; the gradient goes into a
// vector indexed like H. The marginalizations and the device's core take their terms
// from here; the window solver and the marginalizations share FactorAssembly
// (factor_assembly.h); KeptSystemSolver adds its factors' terms into its kept pattern
// itself (bench/RESULTS.md, issue 22, "Round 3").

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

// The normal equations of `factors`, prior factors (MarginalPriorCost) among them,
// through FactorAssembly (the window solver's assembly: fixed-size products for
// relative-pose factors, a prior factor's Jᵀ(Λδ + g) and J_iᵀΛ_ijJ_j from its marginal
// as it is): each factor's Jᵀr into *gradient and add(row, col, block) for every
// ordered pair of its placed blocks (both triangles), factor by factor. Fails naming
// the first factor that cannot be evaluated at the problem's values or whose residual
// is not finite. The marginalizations' assembly; the device's core
// (core_condensation.cc) still calls AddFactorNormalEquations with its edges alone.
Status AddNormalEquations(const GraphProblem& problem, const std::vector<FactorId>& factors,
                          const TangentPlacement& placement, Eigen::VectorXd* gradient,
                          const std::function<void(int, int, const Eigen::MatrixXd&)>& add);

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

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_NORMAL_EQUATIONS_H_
