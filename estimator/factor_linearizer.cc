#include "estimator/factor_linearizer.h"

#include <ceres/cost_function.h>

#include "factors/pose_manifolds.h"

namespace csslam {

FactorLinearizer::FactorLinearizer()
    : manifolds_{MakeManifold(VariableType::kPose2), MakeManifold(VariableType::kPose3),
                 MakeManifold(VariableType::kPoint3)} {}

bool FactorLinearizer::Linearize(const GraphProblem& problem, FactorId id,
                                 const std::function<int(Key)>& offset,
                                 Eigen::VectorXd* residual, Blocks* blocks) const {
  const std::vector<Key>& keys = problem.FactorKeys(id);
  const ceres::CostFunction* cost = problem.CostFunction(id);
  const int m = cost->num_residuals();
  std::vector<const double*> parameters;
  std::vector<RowMatrix> ambient(keys.size());
  std::vector<double*> jacobians;
  for (size_t k = 0; k < keys.size(); ++k) {
    parameters.push_back(problem.Value(keys[k]).data());
    ambient[k].resize(m, AmbientSize(problem.Type(keys[k])));
    jacobians.push_back(ambient[k].data());
  }
  residual->resize(m);
  if (!cost->Evaluate(parameters.data(), residual->data(), jacobians.data()) ||
      !residual->allFinite()) {
    return false;
  }
  blocks->clear();
  for (size_t k = 0; k < keys.size(); ++k) {
    const int at = offset(keys[k]);
    if (at < 0) continue;
    const VariableType type = problem.Type(keys[k]);
    if (PlusJacobianIsIdentity(type)) {
      blocks->emplace_back(at, std::move(ambient[k]));
      continue;
    }
    const ceres::Manifold& manifold = *manifolds_[static_cast<int>(type)];
    RowMatrix plus_jacobian(manifold.AmbientSize(), manifold.TangentSize());
    manifold.PlusJacobian(parameters[k], plus_jacobian.data());
    blocks->emplace_back(at, ambient[k] * plus_jacobian);
  }
  return true;
}

bool FactorLinearizer::Residual(const GraphProblem& problem, FactorId id,
                                Eigen::VectorXd* residual) const {
  const std::vector<Key>& keys = problem.FactorKeys(id);
  const ceres::CostFunction* cost = problem.CostFunction(id);
  std::vector<const double*> parameters;
  for (const Key key : keys) parameters.push_back(problem.Value(key).data());
  residual->resize(cost->num_residuals());
  return cost->Evaluate(parameters.data(), residual->data(), nullptr) && residual->allFinite();
}

}  // namespace csslam
