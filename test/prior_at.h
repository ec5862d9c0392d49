#ifndef CSSLAM_TEST_PRIOR_AT_H_
#define CSSLAM_TEST_PRIOR_AT_H_

#include <vector>

#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// A prior's header on `keys`: their types, and their current values in `problem` as its
// linearization point. The test fills information and gradient.
inline LinearizedMarginal PriorAt(const GraphProblem& problem, const std::vector<Key>& keys) {
  LinearizedMarginal prior;
  prior.keys = keys;
  int ambient = 0;
  for (const Key key : keys) {
    prior.types.push_back(problem.Type(key));
    ambient += static_cast<int>(problem.Value(key).size());
  }
  prior.linearization_point.resize(ambient);
  ambient = 0;
  for (const Key key : keys) {
    const Eigen::VectorXd& value = problem.Value(key);
    prior.linearization_point.segment(ambient, value.size()) = value;
    ambient += static_cast<int>(value.size());
  }
  return prior;
}

}  // namespace csslam

#endif  // CSSLAM_TEST_PRIOR_AT_H_
