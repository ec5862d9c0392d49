#include "estimator/linear/factor_assembly.h"

#include <algorithm>
#include <string>

#include "factors/pose_manifolds.h"

namespace csslam {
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
    factor.prior_pose3 = known.prior_pose3;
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
    factor.pose3 = factor.fixed_pose == VariableType::kPose3 ? known.pose3 : nullptr;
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
  Known known{id,    view.cost, view.keys, AsMarginalPrior(view.cost), false, false, 0,
              dynamic_cast<const RelativePose3Cost*>(view.cost)};
  known.prior_identity = known.prior != nullptr &&
                         std::all_of(known.prior->marginal().types.begin(),
                                     known.prior->marginal().types.end(),
                                     PlusJacobianIsIdentity);
  known.prior_pose3 = known.prior != nullptr && !known.prior->marginal().types.empty() &&
                      std::all_of(known.prior->marginal().types.begin(),
                                  known.prior->marginal().types.end(),
                                  [](VariableType type) { return type == VariableType::kPose3; });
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

}  // namespace csslam
