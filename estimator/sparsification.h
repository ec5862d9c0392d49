#ifndef CSSLAM_ESTIMATOR_SPARSIFICATION_H_
#define CSSLAM_ESTIMATOR_SPARSIFICATION_H_

#include <utility>
#include <vector>

#include "base/status.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// Information sparsification of a dense marginal (Λ, g) at x̄ into small pieces, each
// itself a LinearizedMarginal on one or two variables (docs/marginalization.md):
//  - Global Priors: one unary piece per variable with the information of its marginal
//    covariance, (Σ_ii)⁻¹, Σ = Λ⁻¹: every correlation dropped.
//  - Chow-Liu tree: the maximum mutual-information spanning tree over the variables,
//    as a root piece (its marginal) and one pairwise piece per edge (the child's
//    conditional on its parent). Their sum is exactly the information of the
//    tree-structured Gaussian that keeps Σ's blocks on the diagonal and the edges.
// Both keep the gradient: the pieces' linear terms add up to g, so the prior's slope
// at x̄ is the marginal's, only its curvature is approximated.
enum class SparsificationMethod { kGlobalPriors, kChowLiuTree };

struct SparsificationOptions {
  // Λ of spatial summaries is singular; Σ is taken of Λ + ε·max(diag Λ)·I, which gives
  // unconstrained directions a vanishing information instead of an infinite one. The
  // server's summaries use a larger ε (ServerOptions::summary_sparsification).
  double relative_regularization = 1e-9;
};

struct SparsificationSummary {
  std::vector<std::pair<int, int>> tree_edges;  ///< (parent, child) block indices
  int root = -1;
};

Status Sparsify(const LinearizedMarginal& marginal, SparsificationMethod method,
                const SparsificationOptions& options,
                std::vector<LinearizedMarginal>* pieces,
                SparsificationSummary* summary = nullptr);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_SPARSIFICATION_H_
