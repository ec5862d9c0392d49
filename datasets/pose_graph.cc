#include "datasets/pose_graph.h"

#include <glog/logging.h>

namespace csslam {

VariableType PoseGraph::pose_type() const {
  CHECK(!vertices.empty()) << "pose_type() of an empty graph";
  return vertices.begin()->second.type;
}

std::vector<Key> PoseGraph::OrderedKeys() const {
  std::vector<Key> keys;
  keys.reserve(vertices.size());
  for (const auto& [key, vertex] : vertices) keys.push_back(key);
  return keys;
}

PoseGraph PoseGraph::Prefix(int num_poses) const {
  PoseGraph prefix;
  for (const auto& [key, vertex] : vertices) {
    if (prefix.NumPoses() >= num_poses) break;
    prefix.vertices[key] = vertex;
  }
  for (const Edge& edge : edges) {
    if (prefix.vertices.count(edge.from) && prefix.vertices.count(edge.to)) {
      prefix.edges.push_back(edge);
    }
  }
  for (const Key key : fixed) {
    if (prefix.vertices.count(key)) prefix.fixed.insert(key);
  }
  return prefix;
}

}  // namespace csslam
