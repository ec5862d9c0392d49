#ifndef CSSLAM_OFFLOAD_SEPARATORS_H_
#define CSSLAM_OFFLOAD_SEPARATORS_H_

#include <map>
#include <vector>

#include "estimator/graph_problem.h"

namespace csslam {

enum class SeparatorPolicy {
  kTemporal,  ///< the W most recent poses
  // The W poses nearest to the latest one in the server's estimate, and the newest
  // poses that arrived since the previous summary (SelectSeparators' `recent`).
  kSpatial,
};

// Picks W separator poses among the problem's variables, plus every landmark that one
// of them observes (so the device can use new observations of them). `arrival_order`
// lists the keys in the order they arrived (latest last). kSpatial also keeps the
// `recent` newest poses: the device's own chain since the previous summary, which the
// steps still in flight connect to. Why: without them a spatial summary dropped the
// poses the device's next steps close loops on (on sphere2500 the previous ring, ahead
// of the summary's neighbourhood by the time it applies), and those edges waited a
// summary: W = 100 spatial 1.08 m against the baseline's 0.18 (bench/RESULTS.md,
// "Right in 3D, second round"). Returns keys in ascending order.
std::vector<Key> SelectSeparators(const GraphProblem& problem,
                                  const std::vector<Key>& arrival_order,
                                  SeparatorPolicy policy, int separator_size, int recent = 0);

// SelectSeparators' `recent` for a kSpatial summary (0 otherwise): how many of the
// newest poses of `arrival_order` arrived after step `last_summary_step` (by
// `arrival_step`, each key's step), at most `separator_size`. The server of one device
// and a shared map's server (per device) both count them so.
int PosesSinceLastSummary(const GraphProblem& problem, const std::vector<Key>& arrival_order,
                          const std::map<Key, int>& arrival_step, int last_summary_step,
                          SeparatorPolicy policy, int separator_size);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SEPARATORS_H_
