#include "estimator/linear/prior_term.h"

#include "factors/pose_manifolds.h"

namespace csslam {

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
