#ifndef CSSLAM_TEST_LARGEST_DIFFERENCE_H_
#define CSSLAM_TEST_LARGEST_DIFFERENCE_H_

#include <algorithm>

#include <Eigen/Core>

#include "estimator/graph_problem.h"
#include "factors/pose_manifolds.h"

namespace csslam {

// The largest tangent coordinate of a's values minus b's, over a's variables (b has
// them too): how far apart two solves of the same problem ended.
inline double LargestDifference(const GraphProblem& a, const GraphProblem& b) {
  double largest = 0.0;
  for (const Key key : a.Keys()) {
    const VariableType type = a.Type(key);
    Eigen::VectorXd delta(TangentSize(type));
    MinusWithJacobian(type, a.Value(key).data(), b.Value(key).data(), delta.data(), nullptr);
    largest = std::max(largest, delta.lpNorm<Eigen::Infinity>());
  }
  return largest;
}

}  // namespace csslam

#endif  // CSSLAM_TEST_LARGEST_DIFFERENCE_H_
