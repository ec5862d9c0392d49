#ifndef CSSLAM_ESTIMATOR_LINEAR_PRIOR_TERM_H_
#define CSSLAM_ESTIMATOR_LINEAR_PRIOR_TERM_H_

#include <functional>
#include <vector>

#include <Eigen/Core>

#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// A prior away from its point, as an iterative solver evaluates it at the values x of
// every iteration: δ = x ⊟ x̄ per block, the pull Λδ + g (the cost's gradient in δ),
// the cost ½δᵀΛδ + gᵀδ, and (linearize) each block's tangent Jacobian
// J_i = ∂δ_i/∂ε_i = MinusJacobian(x_i, x̄_i)·PlusJacobian(x_i), the Jacobian of the
// Minus map at the actual x (docs/marginalization.md §2). The gradient is then
// Σ_j J_jᵀ pull_j (AddGradient) and the curvature J_iᵀΛ_ijJ_j (Curvature).
class PriorTerm {
 public:
  // A block's PlusJacobian (ambient x tangent, SE(3): 7 x 6) and its tangent Jacobian.
  using PlusJacobian =
      Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, 7, 6>;
  using Jacobian = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, 7, 7>;
  using Block = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 7, 7>;

  // Evaluates `prior` (kept by reference until the next Evaluate) at the values of its
  // keys in `problem`; returns the cost. With `linearize`, the Jacobians of the blocks
  // whose plus_jacobian(i) is not null (the others: held fixed).
  double Evaluate(const LinearizedMarginal& prior, const GraphProblem& problem,
                  const std::function<const PlusJacobian*(int)>& plus_jacobian,
                  bool linearize);

  // The cost ½δᵀΛδ + gᵀδ from δ and its pull Λδ + g (one product with Λ, not two);
  // every evaluation of a prior away from its point forms it so.
  static double Cost(const Eigen::VectorXd& delta, const Eigen::VectorXd& pull,
                     const Eigen::VectorXd& gradient) {
    return 0.5 * delta.dot(pull - gradient) + gradient.dot(delta);
  }

  // Λδ + g.
  const Eigen::VectorXd& pull() const { return pull_; }
  // Block i's tangent offset in δ.
  int offset(int i) const { return offset_[i]; }
  // dst += J_jᵀ pull_j (dst: block j's tangent segment of the caller's gradient).
  template <typename Destination>
  void AddGradient(int j, Destination&& dst) const {
    dst.noalias() += jacobian_[j].transpose() * pull_.segment(offset_[j], jacobian_[j].rows());
  }
  // J_iᵀ Λ_ij J_j.
  Block Curvature(int i, int j) const {
    return jacobian_[i].transpose() *
           prior_->information.block(offset_[i], offset_[j], jacobian_[i].rows(),
                                     jacobian_[j].rows()) *
           jacobian_[j];
  }

 private:
  const LinearizedMarginal* prior_ = nullptr;
  Eigen::VectorXd delta_;
  Eigen::VectorXd pull_;
  std::vector<Jacobian> jacobian_;
  std::vector<int> offset_;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEAR_PRIOR_TERM_H_
