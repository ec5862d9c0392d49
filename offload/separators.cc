#include "offload/separators.h"

#include <algorithm>
#include <set>

#include <glog/logging.h>

#include "datasets/pose_ops.h"

namespace csslam {
namespace {

// The W poses of `arrival_order` (poses only) by the policy.
std::vector<Key> SelectSeparatorPoses(const GraphProblem& problem,
                                      const std::vector<Key>& arrival_order,
                                      SeparatorPolicy policy, int separator_size, int recent);

}  // namespace

std::vector<Key> SelectSeparators(const GraphProblem& problem,
                                  const std::vector<Key>& arrival_order,
                                  SeparatorPolicy policy, int separator_size, int recent) {
  CHECK_GT(separator_size, 0);
  CHECK_GE(recent, 0);
  std::vector<Key> poses;
  poses.reserve(arrival_order.size());
  for (const Key key : arrival_order) {
    if (IsPose(problem.Type(key))) poses.push_back(key);
  }
  std::vector<Key> selected =
      SelectSeparatorPoses(problem, poses, policy, separator_size, recent);
  std::set<Key> landmarks;
  for (const Key pose : selected) {
    for (const FactorId id : problem.FactorsOf(pose)) {
      for (const Key key : problem.FactorKeys(id)) {
        if (problem.Type(key) == VariableType::kPoint3) landmarks.insert(key);
      }
    }
  }
  selected.insert(selected.end(), landmarks.begin(), landmarks.end());
  std::sort(selected.begin(), selected.end());
  return selected;
}

namespace {

std::vector<Key> SelectSeparatorPoses(const GraphProblem& problem,
                                      const std::vector<Key>& arrival_order,
                                      SeparatorPolicy policy, int separator_size, int recent) {
  const int n = static_cast<int>(arrival_order.size());
  const int w = std::min(separator_size, n);
  std::vector<Key> selected;
  if (policy == SeparatorPolicy::kTemporal) {
    selected.assign(arrival_order.end() - w, arrival_order.end());
  } else {
    const Key latest = arrival_order.back();
    const VariableType type = problem.Type(latest);
    const Eigen::VectorXd center = Translation(type, problem.Value(latest));
    std::vector<std::pair<double, int>> by_distance;  // (distance², arrival rank)
    by_distance.reserve(n);
    for (int i = 0; i < n; ++i) {
      const Eigen::VectorXd t = Translation(type, problem.Value(arrival_order[i]));
      by_distance.emplace_back((t - center).squaredNorm(), -i);  // ties: most recent
    }
    std::partial_sort(by_distance.begin(), by_distance.begin() + w, by_distance.end());
    std::vector<bool> chosen(n, false);
    for (int i = 0; i < w; ++i) chosen[-by_distance[i].second] = true;
    for (int i = std::max(0, n - recent); i < n; ++i) chosen[i] = true;
    for (int i = 0; i < n; ++i) {
      if (chosen[i]) selected.push_back(arrival_order[i]);
    }
  }
  std::sort(selected.begin(), selected.end());
  return selected;
}

}  // namespace

int PosesSinceLastSummary(const GraphProblem& problem, const std::vector<Key>& arrival_order,
                          const std::map<Key, int>& arrival_step, int last_summary_step,
                          SeparatorPolicy policy, int separator_size) {
  if (policy != SeparatorPolicy::kSpatial) return 0;
  int recent = 0;
  for (auto key = arrival_order.rbegin(); key != arrival_order.rend(); ++key) {
    const auto step = arrival_step.find(*key);
    if (recent >= separator_size || step == arrival_step.end() ||
        step->second <= last_summary_step) {
      break;
    }
    if (IsPose(problem.Type(*key))) ++recent;
  }
  return recent;
}

}  // namespace csslam
