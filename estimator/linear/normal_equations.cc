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

void AddPriorFactorNormalEquations(
    const MarginalPriorCost& prior, const GraphProblem& problem,
    const TangentPlacement& placement, Eigen::VectorXd* gradient,
    const std::function<void(int, int, const Eigen::MatrixXd&)>& add) {
  const LinearizedMarginal& marginal = prior.marginal();
  const int blocks = static_cast<int>(marginal.keys.size());
  std::vector<int> offsets(blocks);
  std::vector<PriorTerm::PlusJacobian> plus(blocks);
  for (int i = 0; i < blocks; ++i) {
    offsets[i] = placement(marginal.keys[i]);
    if (offsets[i] < 0) continue;
    const VariableType type = marginal.types[i];
    plus[i].resize(AmbientSize(type), TangentSize(type));
    if (PlusJacobianIsIdentity(type)) {
      plus[i].setIdentity();
    } else {
      MakeManifold(type)->PlusJacobian(problem.Value(marginal.keys[i]).data(), plus[i].data());
    }
  }
  PriorTerm term;
  term.Evaluate(marginal, problem,
                [&](int i) { return offsets[i] >= 0 ? &plus[i] : nullptr; }, true);
  for (int j = 0; j < blocks; ++j) {
    if (offsets[j] < 0) continue;
    const int nj = TangentSize(marginal.types[j]);
    term.AddGradient(j, gradient->segment(offsets[j], nj));
    for (int i = 0; i < blocks; ++i) {
      if (offsets[i] >= 0) add(offsets[i], offsets[j], Eigen::MatrixXd(term.Curvature(i, j)));
    }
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
