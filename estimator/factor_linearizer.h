#ifndef CSSLAM_ESTIMATOR_FACTOR_LINEARIZER_H_
#define CSSLAM_ESTIMATOR_FACTOR_LINEARIZER_H_

#include <functional>
#include <memory>
#include <utility>
#include <vector>

#include <ceres/manifold.h>
#include <Eigen/Core>

#include "estimator/graph_problem.h"

namespace csslam {

// One factor of a GraphProblem linearized at the problem's current values: its
// residual and its Jacobian in the tangent coordinates of each variable the caller
// places (the others are held fixed). Shared by the marginalizations and the device's
// core condensation; owns one manifold per variable type.
class FactorLinearizer {
 public:
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // (tangent offset of the variable in the caller's system, tangent Jacobian)
  using Blocks = std::vector<std::pair<int, RowMatrix>>;

  FactorLinearizer();

  // `offset` gives a variable's tangent offset, or -1 to hold it fixed. False when the
  // factor cannot be evaluated at the current values or its residual is not finite.
  bool Linearize(const GraphProblem& problem, FactorId id,
                 const std::function<int(Key)>& offset, Eigen::VectorXd* residual,
                 Blocks* blocks) const;
  // The residual alone; false as Linearize.
  bool Residual(const GraphProblem& problem, FactorId id, Eigen::VectorXd* residual) const;

 private:
  std::unique_ptr<ceres::Manifold> manifolds_[3];  // by VariableType
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_FACTOR_LINEARIZER_H_
