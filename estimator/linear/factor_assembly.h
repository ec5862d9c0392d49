#ifndef CSSLAM_ESTIMATOR_LINEAR_FACTOR_ASSEMBLY_H_
#define CSSLAM_ESTIMATOR_LINEAR_FACTOR_ASSEMBLY_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/manifold.h>
#include <Eigen/Core>

#include "base/status.h"
#include "estimator/graph_problem.h"
#include "estimator/linear/prior_term.h"
#include "estimator/marginal_prior_cost.h"

namespace csslam {

// A free variable of the caller's system as FactorAssembly reads it: its tangent
// columns [offset, offset + tangent) and its Plus Jacobian at the current value.
struct PlacedVariable {
  Key key;
  VariableType type;
  int tangent;
  int ambient;
  int offset;
  double* data;  // the problem's value
  // Ambient x tangent (SE(3): 7 x 6), on no heap; set by UpdatePlusJacobians.
  PriorTerm::PlusJacobian plus_jacobian;
};

// The Gauss-Newton terms of some factors of a GraphProblem over the caller's free
// variables (docs/marginalization.md §1 and §8): per factor its cost, Jᵀr into the
// gradient at each free block's offset and J_aᵀJ_b for each pair of its free blocks;
// a prior factor (MarginalPriorCost) as its marginal, cost ½δᵀΛδ + gᵀδ + c, gradient
// Jᵀ(Λδ + g) and J_aᵀΛ_abJ_b (PriorTerm; Λ's blocks as they are when every block's
// Jacobian is the identity). A relative-pose factor over poses of one type (3
// residuals over SE(2), 6 over SE(3)) takes fixed-size products per block and pair;
// any other factor one dynamic JᵀJ. The layout (blocks, pairs, buffers) is kept
// between evaluations. The window solver (its kept pattern's slots) and the
// marginalizations (AddNormalEquations: triplets) assemble through it.
class FactorAssembly {
 public:
  // Blocks a, b (indices within one factor) of free variables va, vb: va <= vb, each
  // unordered pair once (upper triangle), or every ordered pair (both triangles).
  // `slot` is the caller's (e.g. where the block goes in its pattern).
  struct Pair {
    int a;
    int b;
    int slot;
  };
  // The caller's index of a free variable of `key` (>= 0), -1 for a constant one, -2
  // for one outside the system; sets its value and type.
  using Lookup = std::function<int(Key key, const double** data, VariableType* type)>;
  // Receives a pair's block (rows of a, columns of b; column-major).
  using Block = Eigen::Ref<const Eigen::MatrixXd, 0, Eigen::OuterStride<>>;
  class Sink {
   public:
    virtual ~Sink() = default;
    virtual void AddPair(const Pair& pair, const PlacedVariable& a, const PlacedVariable& b,
                         const Block& block) = 0;
  };

  FactorAssembly();
  ~FactorAssembly();

  // Lays out `factors` of `problem` (kept by pointer until the next Setup), replacing
  // the previous layout. Fails naming a factor that touches a variable outside the
  // system. A factor of the last Setup's list is read from it when the problem has
  // only grown since (GraphProblem::reshapes) and both lists ascend (as FactorIds()).
  Status Setup(const GraphProblem* problem, const std::vector<FactorId>& factors,
               const Lookup& lookup);
  // Variable v becomes rank[v] (the caller's ordering), before BuildPairs.
  void Renumber(const std::vector<int>& rank);
  void BuildPairs(bool both_triangles);

  int factors() const { return static_cast<int>(factors_.size()); }
  int blocks(int f) const { return factors_[f].blocks; }
  // Block k's free variable index, -1 when it is held fixed.
  int variable(int f, int k) const { return block_variable_[factors_[f].first + k]; }
  std::vector<Pair>::iterator pairs_begin(int f) {
    return pairs_.begin() + factors_[f].first_pair;
  }
  std::vector<Pair>::iterator pairs_end(int f) {
    return pairs_.begin() + factors_[f].first_pair + factors_[f].pairs;
  }

  // Each variable's plus_jacobian at its current value.
  void UpdatePlusJacobians(std::vector<PlacedVariable>* variables) const;
  // *cost += each factor's cost at the current values; with a gradient (indexed by the
  // variables' offsets), += its Jᵀr and each pair's block to `sink` (the variables'
  // Plus Jacobians current). False when a factor cannot be evaluated or its residual is
  // not finite (failed(): its index in the factors).
  bool Evaluate(const std::vector<PlacedVariable>& variables, double* cost,
                Eigen::VectorXd* gradient, Sink* sink);
  int failed() const { return failed_; }

 private:
  // A factor's parameter blocks are [first, first + blocks) of the block arrays, its
  // pairs [first_pair, first_pair + pairs) of `pairs_`; its dense pieces live in
  // `buffer_` at the given offsets.
  struct Factor {
    const ceres::CostFunction* cost;
    int residuals;
    int first;
    int blocks;
    int columns;      // free tangent columns
    int residual_at;  // residuals
    int tangent_at;   // free blocks' tangent Jacobians side by side (row-major)
    int gram_at;      // their JᵀJ (column-major)
    int gradient_at;  // Jᵀr
    int first_pair;
    int pairs;
    // A relative-pose factor over poses of one type: the fixed-size path. kPoint3: any
    // other factor.
    VariableType fixed_pose;
    // A prior factor: no residuals or Jacobians in `buffer_`. Null for any other.
    const MarginalPriorCost* prior;
    // Every block of the prior with identity Jacobians (SE(2), points): Λδ + g and Λ's
    // blocks as they are, without PriorTerm's per-block products. Why: the sparsified
    // summaries' hundreds of one- and two-pose pieces in every whole-window solve.
    bool prior_identity;
  };
  template <int kResiduals, int kAmbient, int kTangent>
  void LinearizePose(const Factor& factor, const std::vector<PlacedVariable>& variables,
                     Eigen::VectorXd* gradient, Sink* sink);
  void LinearizeGeneral(const Factor& factor, const std::vector<PlacedVariable>& variables,
                        Eigen::VectorXd* gradient, Sink* sink);
  void EvaluatePrior(const Factor& factor, const std::vector<PlacedVariable>& variables,
                     double* cost, Eigen::VectorXd* gradient, Sink* sink);

  // What a factor is, as the problem holds it (its cost and keys do not change).
  struct Known {
    FactorId id;
    const ceres::CostFunction* cost;
    const std::vector<Key>* keys;
    const MarginalPriorCost* prior;
    bool prior_identity;
    int residuals;
  };
  Known Read(FactorId id) const;

  std::unique_ptr<ceres::Manifold> manifolds_[3];  // by VariableType
  const GraphProblem* problem_ = nullptr;
  // The last Setup's factors in ascending ids (empty when they were not), of the
  // problem `known_instance_` with `known_reshapes_`. Why: a step's window is the last
  // one's and a few new factors; reading each from the problem was a third of a
  // whole-window setup (bench/RESULTS.md, issue 22, "5th round").
  std::vector<Known> known_, next_known_;
  std::uint64_t known_instance_ = 0;
  std::uint64_t known_reshapes_ = 0;
  std::vector<Factor> factors_;
  std::vector<const double*> block_parameter_;
  std::vector<double*> block_jacobian_;  // ambient Jacobian, in `buffer_`
  std::vector<int> block_jacobian_at_;
  std::vector<int> block_variable_;  // free variable index, -1 fixed
  std::vector<int> block_column_;    // its columns in the factor's tangent, -1 fixed
  std::vector<Pair> pairs_;
  std::vector<double> buffer_;
  PriorTerm prior_term_;  // the prior factor being evaluated
  // An identity-Jacobian prior factor's δ, Λδ + g and block offsets in δ.
  Eigen::VectorXd prior_delta_;
  Eigen::VectorXd prior_pull_;
  std::vector<int> prior_offsets_;
  int failed_ = -1;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_FACTOR_ASSEMBLY_H_
