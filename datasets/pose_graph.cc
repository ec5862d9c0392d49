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

}  // namespace csslam
