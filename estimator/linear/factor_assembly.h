#ifndef CSSLAM_ESTIMATOR_LINEAR_FACTOR_ASSEMBLY_H_
#define CSSLAM_ESTIMATOR_LINEAR_FACTOR_ASSEMBLY_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <type_traits>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/manifold.h>
#include <Eigen/Core>

#include "base/status.h"
#include "estimator/graph_problem.h"
#include "estimator/linear/prior_term.h"
#include "estimator/marginal_prior_cost.h"
#include "factors/pose_manifolds.h"
#include "factors/relative_pose3_cost.h"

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
  using RowMajorMatrix =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // One pair's block of the general path (tangent at most 7), on the stack.
  using SmallBlock =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 7, 7>;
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
  // variables' offsets), += its Jᵀr and each pair's block to
  // add_pair(pair, a, b, block) (rows of a, columns of b; an Eigen matrix or block
  // expression; the variables' Plus Jacobians current). False when a factor cannot be
  // evaluated or its residual is not finite (failed(): its index in the factors).
  // A template: the window solver's slots take each block as it is computed (a
  // fixed-size product), as its own loop did (the same linearization time).
  template <typename AddPair>
  bool Evaluate(const std::vector<PlacedVariable>& variables, double* cost,
                Eigen::VectorXd* gradient, AddPair&& add_pair);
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
    // An SE(3) relative-pose factor: its tangent Jacobians straight into the tangent
    // buffer (RelativePose3Cost::EvaluateTangent), no ambient ones. Null for any other.
    const RelativePose3Cost* pose3;
    // A prior factor: no residuals or Jacobians in `buffer_`. Null for any other.
    const MarginalPriorCost* prior;
    // Every block of the prior with identity Jacobians (SE(2), points): Λδ + g and Λ's
    // blocks as they are, without PriorTerm's per-block products. Why: the sparsified
    // summaries' hundreds of one- and two-pose pieces in every whole-window solve.
    bool prior_identity;
    // Every block of the prior an SE(3) pose: fixed-size 6 x 6 Jacobians (the closed-form
    // MinusWithTangentJacobian) and products, without PriorTerm's. Why: the same
    // pieces on SE(3) windows, a fifth of their linearization through PriorTerm.
    bool prior_pose3;
  };
  template <int kResiduals, int kAmbient, int kTangent, typename AddPair>
  void LinearizePose(const Factor& factor, const std::vector<PlacedVariable>& variables,
                     Eigen::VectorXd* gradient, AddPair& add_pair);
  // The gradient and pairs of a factor whose tangent Jacobians are in the buffer.
  template <int kResiduals, int kTangent, typename AddPair>
  void AddPoseTerms(const Factor& factor, const std::vector<PlacedVariable>& variables,
                    Eigen::VectorXd* gradient, AddPair& add_pair);
  template <typename AddPair>
  void LinearizeGeneral(const Factor& factor, const std::vector<PlacedVariable>& variables,
                        Eigen::VectorXd* gradient, AddPair& add_pair);
  template <typename AddPair>
  void EvaluatePrior(const Factor& factor, const std::vector<PlacedVariable>& variables,
                     double* cost, Eigen::VectorXd* gradient, AddPair& add_pair);

  // What a factor is, as the problem holds it (its cost and keys do not change).
  struct Known {
    FactorId id;
    const ceres::CostFunction* cost;
    const std::vector<Key>* keys;
    const MarginalPriorCost* prior;
    bool prior_identity;
    bool prior_pose3;
    int residuals;
    const RelativePose3Cost* pose3;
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
  // An identity-Jacobian prior factor's δ, Λδ + g and block offsets in δ; an SE(3)
  // one's block Jacobians too.
  Eigen::VectorXd prior_delta_;
  Eigen::VectorXd prior_pull_;
  std::vector<int> prior_offsets_;
  using Pose3Jacobian = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
  std::vector<Pose3Jacobian> prior_jacobians_;
  int failed_ = -1;
};

// The evaluation (templates: the caller's add_pair inlined).

template <int kResiduals, int kAmbient, int kTangent, typename AddPair>
void FactorAssembly::LinearizePose(const Factor& factor,
                                   const std::vector<PlacedVariable>& variables,
                                   Eigen::VectorXd* gradient, AddPair& add_pair) {
  using Ambient = Eigen::Matrix<double, kResiduals, kAmbient, Eigen::RowMajor>;
  using Plus = Eigen::Matrix<double, kAmbient, kTangent, Eigen::RowMajor>;
  using Tangent = Eigen::Matrix<double, kResiduals, kTangent, Eigen::RowMajor>;
  double* buffer = buffer_.data();
  // Block k's tangent Jacobian (its own kResiduals x kTangent row-major piece of the
  // tangent buffer, at its columns' place).
  auto tangent = [&](int k) {
    return Eigen::Map<Tangent>(buffer + factor.tangent_at +
                               kResiduals * block_column_[factor.first + k]);
  };
  for (int k = 0; k < factor.blocks; ++k) {
    const int v = block_variable_[factor.first + k];
    if (v < 0) continue;
    const PlacedVariable& variable = variables[v];
    tangent(k).noalias() = Eigen::Map<const Ambient>(block_jacobian_[factor.first + k]) *
                           Eigen::Map<const Plus>(variable.plus_jacobian.data());
  }
  AddPoseTerms<kResiduals, kTangent>(factor, variables, gradient, add_pair);
}

// Block k's tangent Jacobian is its own kResiduals x kTangent row-major piece of the
// tangent buffer, at its columns' place.
template <int kResiduals, int kTangent, typename AddPair>
void FactorAssembly::AddPoseTerms(const Factor& factor,
                                  const std::vector<PlacedVariable>& variables,
                                  Eigen::VectorXd* gradient, AddPair& add_pair) {
  using Tangent = Eigen::Matrix<double, kResiduals, kTangent, Eigen::RowMajor>;
  using Product = Eigen::Matrix<double, kTangent, kTangent>;
  double* buffer = buffer_.data();
  const Eigen::Map<const Eigen::Matrix<double, kResiduals, 1>> residual(buffer +
                                                                        factor.residual_at);
  auto tangent = [&](int k) {
    return Eigen::Map<Tangent>(buffer + factor.tangent_at +
                               kResiduals * block_column_[factor.first + k]);
  };
  for (int k = 0; k < factor.blocks; ++k) {
    const int v = block_variable_[factor.first + k];
    if (v < 0) continue;
    gradient->template segment<kTangent>(variables[v].offset).noalias() +=
        tangent(k).transpose() * residual;
  }
  for (int p = factor.first_pair; p < factor.first_pair + factor.pairs; ++p) {
    const Pair& pair = pairs_[p];
    const Product block = tangent(pair.a).transpose() * tangent(pair.b);
    add_pair(pair, variables[block_variable_[factor.first + pair.a]],
                  variables[block_variable_[factor.first + pair.b]], block);
  }
}

template <typename AddPair>
void FactorAssembly::LinearizeGeneral(const Factor& factor,
                                      const std::vector<PlacedVariable>& variables,
                                      Eigen::VectorXd* gradient, AddPair& add_pair) {
  double* buffer = buffer_.data();
  const int m = factor.residuals;
  const Eigen::Map<const Eigen::VectorXd> residual(buffer + factor.residual_at, m);
  Eigen::Map<RowMajorMatrix> tangent(buffer + factor.tangent_at, m, factor.columns);
  for (int k = 0; k < factor.blocks; ++k) {
    const int v = block_variable_[factor.first + k];
    if (v < 0) continue;
    const PlacedVariable& variable = variables[v];
    tangent.middleCols(block_column_[factor.first + k], variable.tangent).noalias() =
        Eigen::Map<const RowMajorMatrix>(block_jacobian_[factor.first + k], m, variable.ambient) *
        variable.plus_jacobian;
  }
  Eigen::Map<Eigen::VectorXd> tangent_gradient(buffer + factor.gradient_at, factor.columns);
  tangent_gradient.noalias() = tangent.transpose() * residual;
  Eigen::Map<Eigen::MatrixXd> gauss_newton(buffer + factor.gram_at, factor.columns,
                                           factor.columns);
  gauss_newton.noalias() = tangent.transpose() * tangent;
  for (int k = 0; k < factor.blocks; ++k) {
    const int v = block_variable_[factor.first + k];
    if (v < 0) continue;
    const PlacedVariable& variable = variables[v];
    gradient->segment(variable.offset, variable.tangent) +=
        tangent_gradient.segment(block_column_[factor.first + k], variable.tangent);
  }
  for (int p = factor.first_pair; p < factor.first_pair + factor.pairs; ++p) {
    const Pair& pair = pairs_[p];
    const int ka = factor.first + pair.a, kb = factor.first + pair.b;
    const int ca = block_column_[ka], cb = block_column_[kb];
    const PlacedVariable& va = variables[block_variable_[ka]];
    const PlacedVariable& vb = variables[block_variable_[kb]];
    const int na = va.tangent, nb = vb.tangent;
    // JᵀJ is symmetric; its upper triangle holds the pair in the factor's block order.
    const SmallBlock block = ca <= cb
                                  ? SmallBlock(gauss_newton.block(ca, cb, na, nb))
                                  : SmallBlock(gauss_newton.block(cb, ca, nb, na).transpose());
    add_pair(pair, va, vb, block);
  }
}

template <typename AddPair>
void FactorAssembly::EvaluatePrior(const Factor& factor,
                                   const std::vector<PlacedVariable>& variables, double* cost,
                                   Eigen::VectorXd* gradient, AddPair& add_pair) {
  const LinearizedMarginal& marginal = factor.prior->marginal();
  if (factor.prior_identity) {
    prior_delta_.resize(marginal.TangentDimension());
    prior_offsets_.resize(factor.blocks);
    for (int k = 0, a = 0, t = 0; k < factor.blocks; ++k) {
      const VariableType type = marginal.types[k];
      MinusWithJacobian(type, block_parameter_[factor.first + k],
                        marginal.linearization_point.data() + a, prior_delta_.data() + t,
                        nullptr);
      prior_offsets_[k] = t;
      a += AmbientSize(type);
      t += TangentSize(type);
    }
    prior_pull_.noalias() = marginal.information * prior_delta_;
    prior_pull_ += marginal.gradient;
    *cost += factor.prior->constant() +
             PriorTerm::Cost(prior_delta_, prior_pull_, marginal.gradient);
    if (gradient == nullptr) return;
    for (int k = 0; k < factor.blocks; ++k) {
      const int v = block_variable_[factor.first + k];
      if (v < 0) continue;
      const PlacedVariable& variable = variables[v];
      gradient->segment(variable.offset, variable.tangent) +=
          prior_pull_.segment(prior_offsets_[k], variable.tangent);
    }
    for (int p = factor.first_pair; p < factor.first_pair + factor.pairs; ++p) {
      const Pair& pair = pairs_[p];
      const PlacedVariable& a = variables[block_variable_[factor.first + pair.a]];
      const PlacedVariable& b = variables[block_variable_[factor.first + pair.b]];
      add_pair(pair, a, b,
                    marginal.information.block(prior_offsets_[pair.a], prior_offsets_[pair.b],
                                               a.tangent, b.tangent));
    }
    return;
  }
  if (factor.prior_pose3) {
    const int n = marginal.TangentDimension();
    prior_delta_.resize(n);
    prior_jacobians_.resize(factor.blocks);
    for (int k = 0; k < factor.blocks; ++k) {
      const bool free = gradient != nullptr && block_variable_[factor.first + k] >= 0;
      MinusWithTangentJacobian(VariableType::kPose3, block_parameter_[factor.first + k],
                               marginal.linearization_point.data() + 7 * k,
                               prior_delta_.data() + 6 * k,
                               free ? prior_jacobians_[k].data() : nullptr);
    }
    // Λδ + g; the one- and two-pose pieces (a sparsified summary's) by fixed sizes.
    prior_pull_.resize(n);
    auto pull = [&](auto size) {
      constexpr int kN = decltype(size)::value;
      Eigen::Map<Eigen::Matrix<double, kN, 1>>(prior_pull_.data()).noalias() =
          Eigen::Map<const Eigen::Matrix<double, kN, kN>>(marginal.information.data()) *
              Eigen::Map<const Eigen::Matrix<double, kN, 1>>(prior_delta_.data()) +
          Eigen::Map<const Eigen::Matrix<double, kN, 1>>(marginal.gradient.data());
    };
    if (n == 6) {
      pull(std::integral_constant<int, 6>());
    } else if (n == 12) {
      pull(std::integral_constant<int, 12>());
    } else {
      prior_pull_.noalias() = marginal.information * prior_delta_;
      prior_pull_ += marginal.gradient;
    }
    *cost += factor.prior->constant() +
             PriorTerm::Cost(prior_delta_, prior_pull_, marginal.gradient);
    if (gradient == nullptr) return;
    for (int k = 0; k < factor.blocks; ++k) {
      const int v = block_variable_[factor.first + k];
      if (v < 0) continue;
      gradient->template segment<6>(variables[v].offset).noalias() +=
          prior_jacobians_[k].transpose() * prior_pull_.template segment<6>(6 * k);
    }
    for (int p = factor.first_pair; p < factor.first_pair + factor.pairs; ++p) {
      const Pair& pair = pairs_[p];
      const Eigen::Matrix<double, 6, 6> lambda_j =
          marginal.information.template block<6, 6>(6 * pair.a, 6 * pair.b) *
          prior_jacobians_[pair.b];
      const Eigen::Matrix<double, 6, 6> block = prior_jacobians_[pair.a].transpose() * lambda_j;
      add_pair(pair, variables[block_variable_[factor.first + pair.a]],
               variables[block_variable_[factor.first + pair.b]], block);
    }
    return;
  }
  *cost += factor.prior->constant() +
           prior_term_.Evaluate(
               marginal, *problem_,
               [&](int k) {
                 const int v = block_variable_[factor.first + k];
                 return v >= 0 ? &variables[v].plus_jacobian : nullptr;
               },
               gradient != nullptr);
  if (gradient == nullptr) return;
  for (int k = 0; k < factor.blocks; ++k) {
    const int v = block_variable_[factor.first + k];
    if (v < 0) continue;
    const PlacedVariable& variable = variables[v];
    prior_term_.AddGradient(k, gradient->segment(variable.offset, variable.tangent));
  }
  for (int p = factor.first_pair; p < factor.first_pair + factor.pairs; ++p) {
    const Pair& pair = pairs_[p];
    add_pair(pair, variables[block_variable_[factor.first + pair.a]],
                  variables[block_variable_[factor.first + pair.b]],
                  prior_term_.Curvature(pair.a, pair.b));
  }
}

template <typename AddPair>
bool FactorAssembly::Evaluate(const std::vector<PlacedVariable>& variables, double* cost,
                              Eigen::VectorXd* gradient, AddPair&& add_pair) {
  double* buffer = buffer_.data();
  failed_ = -1;
  for (const Factor& factor : factors_) {
    if (factor.prior != nullptr) {
      EvaluatePrior(factor, variables, cost, gradient, add_pair);
      continue;
    }
    const int m = factor.residuals;
    Eigen::Map<Eigen::VectorXd> residual(buffer + factor.residual_at, m);
    if (factor.pose3 != nullptr && gradient != nullptr) {
      auto tangent = [&](int k) {
        return block_variable_[factor.first + k] < 0
                   ? nullptr
                   : buffer + factor.tangent_at + 6 * block_column_[factor.first + k];
      };
      if (!factor.pose3->EvaluateTangent(block_parameter_[factor.first],
                                         block_parameter_[factor.first + 1],
                                         residual.data(), tangent(0), tangent(1)) ||
          !residual.allFinite()) {
        failed_ = static_cast<int>(&factor - factors_.data());
        return false;
      }
      *cost += 0.5 * residual.squaredNorm();
      AddPoseTerms<6, 6>(factor, variables, gradient, add_pair);
      continue;
    }
    if (!factor.cost->Evaluate(block_parameter_.data() + factor.first, residual.data(),
                               gradient != nullptr ? block_jacobian_.data() + factor.first
                                                   : nullptr) ||
        !residual.allFinite()) {
      failed_ = static_cast<int>(&factor - factors_.data());
      return false;
    }
    *cost += 0.5 * residual.squaredNorm();
    if (gradient == nullptr) continue;
    if (factor.fixed_pose == VariableType::kPose2) {
      LinearizePose<3, 3, 3>(factor, variables, gradient, add_pair);
    } else if (factor.fixed_pose == VariableType::kPose3) {
      LinearizePose<6, 7, 6>(factor, variables, gradient, add_pair);
    } else {
      LinearizeGeneral(factor, variables, gradient, add_pair);
    }
  }
  return true;
}

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_FACTOR_ASSEMBLY_H_
