#ifndef CSSLAM_ESTIMATOR_CORE_CONDENSATION_H_
#define CSSLAM_ESTIMATOR_CORE_CONDENSATION_H_

#include <functional>
#include <map>
#include <memory>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Sparse>

#include "base/status.h"
#include "estimator/factor_linearizer.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// The Gauss-Newton model of a fixed part of a problem (its "core": a set of variables,
// the factors among them and Gaussian priors on them), frozen at one linearization
// point x̄, and its Schur complement onto any subset T of the core:
//   ½ εᵀHε + bᵀε  minimized over ε_E (E = core \ T)  =  ½ δᵀΛδ + gᵀδ + const,
//   Λ = H_TT − H_TE H_EE⁻¹ H_ET,  g = b_T − H_TE H_EE⁻¹ b_E,  δ = x_T ⊟ x̄_T.
// Why: a device's summary priors are dense on the boundary (hundreds of tangent
// dimensions); re-forming and re-factoring that block every iteration of every step
// costs tens of milliseconds. Between two summaries the prior is fixed and the factors
// among the separators barely move (the server put them at its optimum), so their model
// is frozen once and only the few core variables that newer factors touch are kept:
// the solve then works on T plus the new variables. At x̄ the condensed problem has
// the same gradient as the full one, so its stationary point is the same to first
// order (docs/marginalization.md §1's argument uses only the gradient).
struct CondensedCoreOptions {
  // Keep the factors' Jacobians at x̄ (their bytes counted) for Recenter.
  bool keep_jacobians = false;
};

class CondensedCore {
 public:
  explicit CondensedCore(const CondensedCoreOptions& options = CondensedCoreOptions());
  ~CondensedCore();
  CondensedCore(const CondensedCore&) = delete;
  CondensedCore& operator=(const CondensedCore&) = delete;

  // Linearizes `factors` of `problem` (each touching only `variables`) at the problem's
  // current values and adds `priors` (each linearized at exactly those values: its
  // linearization point must be the current value of its keys). Variables held
  // constant have no tangent columns (fixed).
  Status Build(const GraphProblem& problem, const std::vector<Key>& variables,
               const std::vector<FactorId>& factors,
               const std::vector<const LinearizedMarginal*>& priors);
  void Clear();
  bool empty() const { return keys_.empty(); }
  bool Contains(Key key) const { return all_.count(key) > 0; }
  const std::vector<Key>& variables() const { return variables_; }

  // The model's marginal onto `keep` (core variables; constant ones are skipped), at
  // x̄. Fails when the eliminated block is not positive definite even after a tiny
  // relative regularization (an eliminated component the model does not anchor is
  // pinned at x̄ by that regularization, which does not change Λ on `keep`).
  Status Marginal(const std::vector<Key>& keep, LinearizedMarginal* marginal);

  // Factors the whole model once (at x̄) so that CondenseOnto can grow the kept set T by a few
  // solves instead of a new elimination per T: the marginal onto T is the inverse of
  // the model's covariance block Σ_TT, and adding variables J to T is a rank update
  // (Λ' from Λ, Σ_TJ and Σ_JJ). Why: newer factors reach a few more core variables
  // almost every step, and each re-elimination (factor H_EE, solve for H_ET) costs
  // milliseconds on the device's real-time path. Fails (and CondenseOnto then eliminates)
  // when the model is not positive definite, e.g. a component no prior anchors.
  // `last`: core variables ordered last in a dense model's factor, so that a first
  // CondenseOnto of exactly these reads their marginal off the factor (L_TT L_TTᵀ) instead of
  // solving for their covariance columns (the relinearization's T; the summary's T).
  Status Factorize(const std::vector<Key>& last = {});
  bool factorized() const { return covariance_ != nullptr; }
  // Adds `keys` (core variables; constant and kept ones are skipped) to T and updates
  // kept() (its blocks in the order they were kept).
  Status CondenseOnto(const std::vector<Key>& keys);
  // The model's marginal onto T at x̄ (empty before the first CondenseOnto).
  const LinearizedMarginal& kept() const { return kept_; }

  // Moves the linearization point to where the model puts the core given the current
  // values of the kept variables (kept(), or the last Marginal's): the eliminated variables to their
  // conditional mean (written into `problem`), the factors relinearized there and the
  // priors re-expressed there (ShiftPriors: exact for SE(2), the Gauss-Newton model of
  // the summary's prior for SE(3)). Why: the frozen model is exact only near x̄; a
  // large correction inside the window (a loop closure) rotates separators enough
  // that relative-pose factors linearized at x̄ mislead. Factorized models are
  // factorized again and keep the same T.
  Status Relinearize(GraphProblem* problem);
  // Relinearize's cheap half, for a factorized model built with keep_jacobians: the
  // same move of the point (the eliminated variables to their conditional mean,
  // written into `problem`, the priors' linear terms shifted), the factors' residuals
  // r evaluated there, and b = J̄ᵀr + the priors' terms from the Jacobians J̄ at the
  // old point; H, its factorization and Λ_T are kept, and kept() gets the new point
  // and g_T = −Λ_T μ_T with μ = −H⁻¹b. Why: a stale model's largest error is in its
  // residuals (they rotate with the variables); this fixes them at a few solves' cost
  // instead of a new factorization. Why J̄ and not the Jacobians at the new point:
  // b must lie in the range of the H it is paired with; with the new Jacobians the
  // weak directions of H (the history's gauge) got gradient without curvature, and
  // the device diverged (M3500 temporal 0.28 -> 0.38-1.9 m). A Relinearize should
  // follow off the real-time path (recentered()).
  Status Recenter(GraphProblem* problem);
  // The point moved by Recenter since the model's curvature was formed.
  bool recentered() const { return recentered_; }

  // Wall time (s) of every dense factorization so far (the dense model's, or a hybrid
  // model's Schur complement onto the priors' variables), not reset by Clear or a new
  // Build: the part of a relinearization that no assembly can avoid, whose size the
  // summary's prior sets (bench/RESULTS.md, "tenth round").
  double dense_factorization_time_s() const { return dense_factorization_time_s_; }

  // Bytes held: the model's sparse Hessian or its factor, gradient, linearization
  // point, priors, the kept marginal and the last elimination's factor.
  std::int64_t Bytes() const;

 private:
  struct Elimination;  // the last Marginal's factorization, for Relinearize
  struct Covariance;   // Factorize's factorization of the whole model
  // The kept blocks' positions in the core's tangent vector.
  std::vector<int> TangentIndices(const std::vector<Key>& keys) const;
  // Build with the priors' part of a sparse model's H given (when its size matches:
  // the priors' curvature unchanged, as in Relinearize) instead of assembled again.
  Status BuildModel(const GraphProblem& problem, std::vector<Key> variables,
                    std::vector<FactorId> factors, std::vector<LinearizedMarginal> priors,
                    Eigen::MatrixXd prior_block);
  // A variable's tangent offset in the model (offset_), -1 for a constant one (the
  // normal equations' TangentPlacement).
  std::function<int(Key)> Placement() const;
  // Adds the priors' linear terms into gradient_.
  void AddPriorGradients();
  // Writes the eliminated variables' conditional mean given the kept ones' current
  // values into `problem` (the factorized model's or the last Marginal's).
  void MoveToConditionalMean(GraphProblem* problem) const;
  // The priors re-expressed at the problem's current values y: the Gauss-Newton model
  // of each original prior ½δᵀΛδ + gᵀδ, δ = x ⊟ x̄, in ε = x ⊟ y, i.e. g' = Jᵀ(g + Λδ_y)
  // and Λ' = JᵀΛJ with J = ∂((y ⊞ ε) ⊟ x̄)/∂ε (block diagonal), always from the
  // summary's original prior, never from an earlier re-expression. For SE(2) and
  // points J = I: g + Λ·(y ⊟ x̄), Λ unchanged. For SE(3) J = diag(I, J_l⁻¹(w)), and
  // taking it for I (as before issue 21) re-expressed the prior wrongly to first order
  // in the rotation it had moved, an error that every relinearization compounded.
  // `keep_curvature`: Λ' not formed (Recenter keeps H). True when some Λ changed.
  bool ShiftPriors(const GraphProblem& problem, bool keep_curvature);
  // Adds prior_block_ into a sparse model's hessian_ (once), for the paths that need
  // the whole H as one sparse matrix (the elimination, CHOLMOD on all of H).
  void AddPriorsToHessian();
  // Factorize's sparse model with the priors' variables and `last` as a dense trailing
  // block (Covariance); false when there is no such split or it is not positive
  // definite (then CHOLMOD factors H whole).
  bool FactorHybrid(const std::vector<Key>& last, Covariance* covariance);
  // covariance->FactorDense(), timed into dense_factorization_time_s_.
  bool FactorDenseTimed(Covariance* covariance);
  // Appends `added` to kept_'s keys, types and linearization point.
  void AppendKept(const std::vector<Key>& added);
  // Largest tangent dimension stored dense (the garage's boundary reaches ~1,500).
  static constexpr int kMaxDenseDimension = 4000;
  const CondensedCoreOptions options_;
  std::vector<FactorId> factors_;
  std::vector<LinearizedMarginal> priors_;
  // The priors as Build was given them, for ShiftPriors; empty when every prior's
  // variables have identity chart Jacobians (SE(2), points), which shift exactly.
  std::vector<LinearizedMarginal> original_priors_;
  std::unique_ptr<Elimination> elimination_;
  std::unique_ptr<Covariance> covariance_;
  LinearizedMarginal kept_;   // the marginal onto T (CondenseOnto)
  Eigen::VectorXd kept_mean_; // μ_T, μ = −H⁻¹b the model's minimizer
  std::vector<Key> variables_;          // as given
  std::map<Key, VariableType> all_;     // every core variable
  std::vector<Key> keys_;               // free variables, tangent order
  std::unordered_map<Key, int> offset_; // tangent offset of each free variable
  std::unordered_map<Key, Eigen::VectorXd> point_;  // x̄ of each free variable
  // Sparse model: the factors' part of H, full symmetric; the priors' part is kept
  // apart and dense (prior_block_, over the priors' free variables prior_keys_ at
  // prior_offset_): their curvature is constant (Relinearize), so it is assembled once
  // per summary, and FactorHybrid copies it into its dense block as it is. Why: stored
  // sparse, the dense prior block (~220,000 entries on M3500) was assembled, added and
  // scattered again at every relinearization, most of its time.
  Eigen::SparseMatrix<double> hessian_;
  bool hessian_has_priors_ = false;     // AddPriorsToHessian ran
  Eigen::MatrixXd prior_block_;
  std::vector<Key> prior_keys_;
  std::unordered_map<Key, int> prior_offset_;
  Eigen::MatrixXd dense_hessian_;       // full symmetric (dense model: dense_)
  bool dense_ = false;
  Eigen::VectorXd gradient_;
  bool recentered_ = false;  // Recenter since the last BuildModel
  // keep_jacobians: each factor's tangent Jacobians at x̄, in factors_' order.
  std::vector<FactorLinearizer::Blocks> jacobians_;
  double dense_factorization_time_s_ = 0.0;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_CORE_CONDENSATION_H_
