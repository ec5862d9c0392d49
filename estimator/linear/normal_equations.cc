#include "estimator/linear/normal_equations.h"

#include <algorithm>
#include <string>
#include <unordered_map>

#include <glog/logging.h>

#include "estimator/linear/factor_assembly.h"
#include "factors/pose_manifolds.h"

namespace csslam {

Status AddFactorGradients(const GraphProblem& problem, const std::vector<FactorId>& factors,
                          const std::vector<FactorLinearizer::Blocks>& jacobians,
                          Eigen::VectorXd* gradient) {
  const FactorLinearizer linearizer;
  Eigen::VectorXd residual;
  for (size_t f = 0; f < factors.size(); ++f) {
    if (!linearizer.Residual(problem, factors[f], &residual)) {
      return Status::Error("factor " + std::to_string(factors[f]) +
                           " cannot be evaluated at the current values");
    }
    for (const auto& [row, j] : jacobians[f]) {
      gradient->segment(row, j.cols()) += j.transpose() * residual;
    }
  }
  return Status::Ok();
}

void AddPriorGradient(const LinearizedMarginal& prior, const TangentPlacement& placement,
                      Eigen::VectorXd* gradient) {
  for (size_t i = 0, a = 0; i < prior.keys.size(); ++i) {
    const int ni = TangentSize(prior.types[i]);
    const int offset = placement(prior.keys[i]);
    if (offset >= 0) gradient->segment(offset, ni) += prior.gradient.segment(a, ni);
    a += ni;
  }
}

Status AddNormalEquations(const GraphProblem& problem, const std::vector<FactorId>& factors,
                          const TangentPlacement& placement, Eigen::VectorXd* gradient,
                          const std::function<void(int, int, const Eigen::MatrixXd&)>& add) {
  // In batches of factors through one assembly: its buffers stay small and are reused
  // (one layout of thousands of factors was fresh megabytes, page-faulted in, per
  // marginalization: bench/RESULTS.md, issue 22, "5th round"). Each factor's terms and
  // the order they are handed on do not depend on the batches.
  constexpr size_t kBatch = 256;
  std::vector<PlacedVariable> variables;
  std::unordered_map<Key, int> index;  // the batch's keys → variable, -1 fixed
  std::vector<FactorId> batch;
  FactorAssembly assembly;
  const auto lookup = [&](Key key, const double** data, VariableType* type) {
    const VariableType key_type = problem.Type(key);
    *data = problem.Value(key).data();
    *type = key_type;
    const auto [it, added] = index.try_emplace(key, static_cast<int>(variables.size()));
    if (!added) return it->second;
    const int offset = placement(key);
    if (offset < 0) {
      it->second = -1;
      return -1;
    }
    // The assembly only reads a variable's value.
    variables.push_back(PlacedVariable{key, key_type, TangentSize(key_type),
                                       AmbientSize(key_type), offset,
                                       const_cast<double*>(*data), {}});
    return it->second;
  };
  for (size_t first = 0; first < factors.size(); first += kBatch) {
    batch.assign(factors.begin() + first,
                 factors.begin() + std::min(factors.size(), first + kBatch));
    variables.clear();
    index.clear();
    const Status status = assembly.Setup(&problem, batch, lookup);
    CHECK(status.ok()) << status.message();  // every key is placed or fixed
    assembly.BuildPairs(true);
    assembly.UpdatePlusJacobians(&variables);
    double cost = 0.0;
    if (!assembly.Evaluate(variables, &cost, gradient,
                           [&add](const FactorAssembly::Pair& /*pair*/, const PlacedVariable& a,
                                  const PlacedVariable& b, const auto& block) {
                             add(a.offset, b.offset, Eigen::MatrixXd(block));
                           })) {
      return Status::Error("factor " + std::to_string(batch[assembly.failed()]) +
                           " cannot be evaluated at the current values");
    }
  }
  return Status::Ok();
}

}  // namespace csslam
