#include "estimator/linear/prior_term.h"

#include "factors/pose_manifolds.h"

namespace csslam {

double PriorTerm::Evaluate(const LinearizedMarginal& prior, const GraphProblem& problem,
                           const std::function<const PlusJacobian*(int)>& plus_jacobian,
                           bool linearize) {
  prior_ = &prior;
  delta_.resize(prior.TangentDimension());
  jacobian_.resize(prior.keys.size());
  offset_.resize(prior.keys.size());
  for (size_t i = 0, a = 0, t = 0; i < prior.keys.size(); ++i) {
    const VariableType type = prior.types[i];
    const int n = TangentSize(type);
    const bool free = linearize && plus_jacobian(static_cast<int>(i)) != nullptr;
    // ∂δ_i/∂ε_i directly (MinusJacobian(x_i, x̄_i)·PlusJacobian(x_i) by the chain rule):
    // SE(3)'s in closed form.
    if (free) jacobian_[i].resize(n, n);
    MinusWithTangentJacobian(type, problem.Value(prior.keys[i]).data(),
                             prior.linearization_point.data() + a, delta_.data() + t,
                             free ? jacobian_[i].data() : nullptr);
    if (!free) jacobian_[i].resize(0, 0);
    offset_[i] = static_cast<int>(t);
    a += AmbientSize(type);
    t += n;
  }
  pull_.noalias() = prior.information * delta_;  // Λδ + g
  pull_ += prior.gradient;
  return Cost(delta_, pull_, prior.gradient);
}

}  // namespace csslam
