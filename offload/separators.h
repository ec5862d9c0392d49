#ifndef CSSLAM_OFFLOAD_SEPARATORS_H_
#define CSSLAM_OFFLOAD_SEPARATORS_H_

#include <vector>

#include "estimator/graph_problem.h"

namespace csslam {

enum class SeparatorPolicy {
  kTemporal,  ///< the W most recent poses
  kSpatial,   ///< the W poses nearest to the latest one in the server's estimate
};

// Picks W separator poses among the problem's variables, plus every landmark that one
// of them observes (so the device can use new observations of them). `arrival_order`
// lists the keys in the order they arrived (latest last). Returns keys in ascending
// order.
std::vector<Key> SelectSeparators(const GraphProblem& problem,
                                  const std::vector<Key>& arrival_order,
                                  SeparatorPolicy policy, int separator_size);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SEPARATORS_H_
