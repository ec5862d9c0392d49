#include "estimator/linear/normal_equations.h"

#include <string>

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

double PriorTerm::Evaluate(const LinearizedMarginal& prior, const GraphProblem& problem,
                           const std::function<const PlusJacobian*(int)>& plus_jacobian,
                           bool linearize) {
  prior_ = &prior;
  delta_.resize(prior.TangentDimension());
  jacobian_.assign(prior.keys.size(), Jacobian());
  offset_.resize(prior.keys.size());
  for (size_t i = 0, a = 0, t = 0; i < prior.keys.size(); ++i) {
    const VariableType type = prior.types[i];
    Jacobian ambient(TangentSize(type), AmbientSize(type));
    MinusWithJacobian(type, problem.Value(prior.keys[i]).data(),
                      prior.linearization_point.data() + a, delta_.data() + t,
                      linearize ? ambient.data() : nullptr);
    const PlusJacobian* plus = linearize ? plus_jacobian(static_cast<int>(i)) : nullptr;
    if (plus != nullptr) jacobian_[i] = ambient * *plus;
    offset_[i] = static_cast<int>(t);
    a += AmbientSize(type);
    t += TangentSize(type);
  }
  Eigen::VectorXd pull = prior.information * delta_ + prior.gradient;  // Λδ + g
  pull_.swap(pull);
  return 0.5 * delta_.dot(pull_ - prior.gradient) + prior.gradient.dot(delta_);
}

}  // namespace csslam
