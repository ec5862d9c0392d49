#include "estimator/linear/factor_assembly.h"

#include <algorithm>
#include <string>

#include "factors/pose_manifolds.h"

namespace csslam {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// One variable's block (tangent at most 7); on the stack.
using SmallMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 7, 7>;

}  // namespace

FactorAssembly::FactorAssembly()
    : manifolds_{MakeManifold(VariableType::kPose2), MakeManifold(VariableType::kPose3),
                 MakeManifold(VariableType::kPoint3)} {}

FactorAssembly::~FactorAssembly() = default;

Status FactorAssembly::Setup(const GraphProblem* problem, const std::vector<FactorId>& factors,
                             const Lookup& lookup) {
  problem_ = problem;
  block_parameter_.clear();
  block_jacobian_at_.clear();
  block_variable_.clear();
  block_column_.clear();
  pairs_.clear();
  factors_.resize(factors.size());
  int buffer_size = 0;
  const bool ascending = std::is_sorted(factors.begin(), factors.end());
  const bool reuse = ascending && problem->instance() == known_instance_ &&
                     problem->reshapes() == known_reshapes_;
  size_t next = 0;  // the first known factor not yet passed
  next_known_.clear();
  for (size_t f = 0; f < factors.size(); ++f) {
    Factor& factor = factors_[f];
    if (reuse) {
      while (next < known_.size() && known_[next].id < factors[f]) ++next;
    }
    const Known known = reuse && next < known_.size() && known_[next].id == factors[f]
                            ? known_[next]
                            : Read(factors[f]);
    if (ascending) next_known_.push_back(known);
    factor.cost = known.cost;
    factor.prior = known.prior;
    factor.prior_identity = known.prior_identity;
    const std::vector<Key>& keys = *known.keys;
    const int m = known.residuals;
    factor.residuals = m;
    factor.first = static_cast<int>(block_parameter_.size());
    factor.blocks = static_cast<int>(keys.size());
    factor.columns = 0;
    factor.first_pair = factor.pairs = 0;
    bool same_pose_type = true;
    VariableType first_type = VariableType::kPoint3;
    factor.residual_at = buffer_size;
    buffer_size += m;
    for (const Key key : keys) {
      const double* data;
      VariableType type;
      const int v = lookup(key, &data, &type);
      if (v == -2) {
        return Status::Error("factor " + std::to_string(factors[f]) + " touches variable " +
                             std::to_string(key) + " outside the solve");
      }
      if (block_parameter_.size() == static_cast<size_t>(factor.first)) first_type = type;
      same_pose_type = same_pose_type && type == first_type;
      block_parameter_.push_back(data);
      block_variable_.push_back(v < 0 ? -1 : v);
      block_column_.push_back(v < 0 ? -1 : factor.columns);
      if (v >= 0) factor.columns += TangentSize(type);
      block_jacobian_at_.push_back(buffer_size);
      buffer_size += m * AmbientSize(type);
    }
    factor.fixed_pose = VariableType::kPoint3;
    if (factor.prior == nullptr && same_pose_type && first_type != VariableType::kPoint3 &&
        m == TangentSize(first_type)) {
      factor.fixed_pose = first_type;
    }
    factor.tangent_at = buffer_size;
    buffer_size += m * factor.columns;
    factor.gram_at = buffer_size;
    buffer_size += factor.columns * factor.columns;
    factor.gradient_at = buffer_size;
    buffer_size += factor.columns;
  }
  known_.swap(next_known_);
  known_instance_ = problem->instance();
  known_reshapes_ = problem->reshapes();
  buffer_.resize(buffer_size);
  block_jacobian_.resize(block_jacobian_at_.size());
  for (size_t k = 0; k < block_jacobian_at_.size(); ++k) {
    block_jacobian_[k] = buffer_.data() + block_jacobian_at_[k];
  }
  return Status::Ok();
}

FactorAssembly::Known FactorAssembly::Read(FactorId id) const {
  const GraphProblem::FactorView view = problem_->ViewFactor(id);
  Known known{id, view.cost, view.keys, AsMarginalPrior(view.cost), false, 0};
  known.prior_identity = known.prior != nullptr &&
                         std::all_of(known.prior->marginal().types.begin(),
                                     known.prior->marginal().types.end(),
                                     PlusJacobianIsIdentity);
  known.residuals = known.prior != nullptr ? 0 : view.cost->num_residuals();
  return known;
}

void FactorAssembly::Renumber(const std::vector<int>& rank) {
  for (int& v : block_variable_) {
    if (v >= 0) v = rank[v];
  }
}

void FactorAssembly::BuildPairs(bool both_triangles) {
  pairs_.clear();
  for (Factor& factor : factors_) {
    factor.first_pair = static_cast<int>(pairs_.size());
    for (int a = 0; a < factor.blocks; ++a) {
      for (int b = 0; b < factor.blocks; ++b) {
        const int va = block_variable_[factor.first + a];
        const int vb = block_variable_[factor.first + b];
        if (va < 0 || vb < 0) continue;
        // Upper triangle: each pair once.
        if (!both_triangles && (va > vb || (va == vb && a > b))) continue;
        pairs_.push_back(Pair{a, b, 0});
      }
    }
    factor.pairs = static_cast<int>(pairs_.size()) - factor.first_pair;
  }
}

void FactorAssembly::UpdatePlusJacobians(std::vector<PlacedVariable>* variables) const {
  for (PlacedVariable& variable : *variables) {
    if (PlusJacobianIsIdentity(variable.type)) {
      variable.plus_jacobian.setIdentity(variable.ambient, variable.tangent);
      continue;
    }
    const ceres::Manifold& manifold = *manifolds_[static_cast<int>(variable.type)];
    variable.plus_jacobian.resize(variable.ambient, variable.tangent);
    manifold.PlusJacobian(variable.data, variable.plus_jacobian.data());
  }
}

template <int kResiduals, int kAmbient, int kTangent>
void FactorAssembly::LinearizePose(const Factor& factor,
                                   const std::vector<PlacedVariable>& variables,
                                   Eigen::VectorXd* gradient, Sink* sink) {
  using Ambient = Eigen::Matrix<double, kResiduals, kAmbient, Eigen::RowMajor>;
  using Plus = Eigen::Matrix<double, kAmbient, kTangent, Eigen::RowMajor>;
  using Tangent = Eigen::Matrix<double, kResiduals, kTangent, Eigen::RowMajor>;
  using Product = Eigen::Matrix<double, kTangent, kTangent>;
  double* buffer = buffer_.data();
  const Eigen::Map<const Eigen::Matrix<double, kResiduals, 1>> residual(buffer +
                                                                        factor.residual_at);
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
    gradient->template segment<kTangent>(variable.offset).noalias() +=
        tangent(k).transpose() * residual;
  }
  for (int p = factor.first_pair; p < factor.first_pair + factor.pairs; ++p) {
    const Pair& pair = pairs_[p];
    const Product block = tangent(pair.a).transpose() * tangent(pair.b);
    sink->AddPair(pair, variables[block_variable_[factor.first + pair.a]],
                  variables[block_variable_[factor.first + pair.b]], block);
  }
}

void FactorAssembly::LinearizeGeneral(const Factor& factor,
                                      const std::vector<PlacedVariable>& variables,
                                      Eigen::VectorXd* gradient, Sink* sink) {
  double* buffer = buffer_.data();
  const int m = factor.residuals;
  const Eigen::Map<const Eigen::VectorXd> residual(buffer + factor.residual_at, m);
  Eigen::Map<RowMatrix> tangent(buffer + factor.tangent_at, m, factor.columns);
  for (int k = 0; k < factor.blocks; ++k) {
    const int v = block_variable_[factor.first + k];
    if (v < 0) continue;
    const PlacedVariable& variable = variables[v];
    tangent.middleCols(block_column_[factor.first + k], variable.tangent).noalias() =
        Eigen::Map<const RowMatrix>(block_jacobian_[factor.first + k], m, variable.ambient) *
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
    const SmallMatrix block = ca <= cb
                                  ? SmallMatrix(gauss_newton.block(ca, cb, na, nb))
                                  : SmallMatrix(gauss_newton.block(cb, ca, nb, na).transpose());
    sink->AddPair(pair, va, vb, block);
  }
}

void FactorAssembly::EvaluatePrior(const Factor& factor,
                                   const std::vector<PlacedVariable>& variables, double* cost,
                                   Eigen::VectorXd* gradient, Sink* sink) {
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
             (0.5 * prior_delta_.dot(prior_pull_ - marginal.gradient) +
              marginal.gradient.dot(prior_delta_));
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
      sink->AddPair(pair, a, b,
                    marginal.information.block(prior_offsets_[pair.a], prior_offsets_[pair.b],
                                               a.tangent, b.tangent));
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
    sink->AddPair(pair, variables[block_variable_[factor.first + pair.a]],
                  variables[block_variable_[factor.first + pair.b]],
                  prior_term_.Curvature(pair.a, pair.b));
  }
}

bool FactorAssembly::Evaluate(const std::vector<PlacedVariable>& variables, double* cost,
                              Eigen::VectorXd* gradient, Sink* sink) {
  double* buffer = buffer_.data();
  failed_ = -1;
  for (const Factor& factor : factors_) {
    if (factor.prior != nullptr) {
      EvaluatePrior(factor, variables, cost, gradient, sink);
      continue;
    }
    const int m = factor.residuals;
    Eigen::Map<Eigen::VectorXd> residual(buffer + factor.residual_at, m);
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
      LinearizePose<3, 3, 3>(factor, variables, gradient, sink);
    } else if (factor.fixed_pose == VariableType::kPose3) {
      LinearizePose<6, 7, 6>(factor, variables, gradient, sink);
    } else {
      LinearizeGeneral(factor, variables, gradient, sink);
    }
  }
  return true;
}

}  // namespace csslam
