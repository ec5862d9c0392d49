#include "datasets/step_stream.h"

#include <algorithm>
#include <cstdint>
#include <map>
#include <unordered_map>

#include <glog/logging.h>

namespace csslam {

std::vector<Step> MakeSteps(const PoseGraph& graph, int poses_per_step) {
  CHECK_GT(poses_per_step, 0);
  const std::vector<Key> keys = graph.OrderedKeys();
  // In 64 bits: poses_per_step may be near INT_MAX (one step).
  const int num_steps = static_cast<int>(
      (static_cast<std::int64_t>(keys.size()) + poses_per_step - 1) / poses_per_step);
  std::vector<Step> steps(num_steps);
  std::unordered_map<Key, int> arrival_step;
  for (int rank = 0; rank < static_cast<int>(keys.size()); ++rank) {
    const int k = rank / poses_per_step;
    steps[k].index = k;
    steps[k].new_poses.push_back(keys[rank]);
    steps[k].file_values.push_back(graph.vertices.at(keys[rank]).value);
    arrival_step[keys[rank]] = k;
  }
  // A landmark arrives with the first pose that observes it.
  std::map<Key, int> landmark_step;
  for (const Edge& edge : graph.edges) {
    if (edge.kind == EdgeKind::kRelativePose) continue;
    const auto from = arrival_step.find(edge.from);
    CHECK(from != arrival_step.end()) << "observation from " << edge.from
                                      << ", not a pose of the graph";
    auto [it, inserted] = landmark_step.emplace(edge.to, from->second);
    if (!inserted) it->second = std::min(it->second, from->second);
  }
  for (const auto& [key, k] : landmark_step) {  // ascending id
    steps[k].new_landmarks.push_back(key);
    steps[k].landmark_file_values.push_back(graph.vertices.at(key).value);
  }
  for (const auto& [key, k] : landmark_step) arrival_step[key] = k;
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    Edge edge = graph.edges[e];
    if (edge.id < 0) edge.id = static_cast<std::int64_t>(e);
    const auto from = arrival_step.find(edge.from);
    const auto to = arrival_step.find(edge.to);
    CHECK(from != arrival_step.end() && to != arrival_step.end())
        << "edge " << edge.from << "->" << edge.to << " to a vertex not in the graph";
    steps[std::max(from->second, to->second)].edges.push_back(std::move(edge));
  }
  return steps;
}

std::map<Key, double> PoseTimes(const std::vector<Step>& steps, double step_period_s) {
  std::map<Key, double> times;
  for (const Step& step : steps) {
    const double n = static_cast<double>(step.new_poses.size());
    for (size_t j = 0; j < step.new_poses.size(); ++j) {
      times[step.new_poses[j]] = (step.index + j / n) * step_period_s;
    }
  }
  return times;
}

}  // namespace csslam
