#include "datasets/pose_graph.h"

#include <glog/logging.h>

namespace csslam {

VariableType PoseGraph::pose_type() const {
  for (const auto& [key, vertex] : vertices) {
    if (IsPose(vertex.type)) return vertex.type;
  }
  LOG(FATAL) << "pose_type() of a graph without poses";
  return VariableType::kPose2;
}

std::vector<Key> PoseGraph::OrderedKeys() const {
  std::vector<Key> keys;
  keys.reserve(vertices.size());
  for (const auto& [key, vertex] : vertices) {
    if (IsPose(vertex.type)) keys.push_back(key);
  }
  return keys;
}

int PoseGraph::NumPoses() const {
  int count = 0;
  for (const auto& [key, vertex] : vertices) count += IsPose(vertex.type) ? 1 : 0;
  return count;
}

int PoseGraph::NumLandmarks() const {
  return static_cast<int>(vertices.size()) - NumPoses();
}

PoseGraph PoseGraph::Prefix(int num_poses) const {
  PoseGraph prefix;
  int poses = 0;
  for (const auto& [key, vertex] : vertices) {
    if (!IsPose(vertex.type)) continue;
    if (poses++ >= num_poses) break;
    prefix.vertices[key] = vertex;
  }
  // A landmark belongs to the prefix once one of its poses does.
  for (const Edge& edge : edges) {
    if (edge.kind != EdgeKind::kRelativePose && prefix.vertices.count(edge.from)) {
      prefix.vertices.emplace(edge.to, vertices.at(edge.to));
    }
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

int MeasurementSize(const Edge& edge) {
  switch (edge.kind) {
    case EdgeKind::kRelativePose: return AmbientSize(edge.type);
    case EdgeKind::kPosePoint: return 3;
    case EdgeKind::kPixel: return 2;
  }
  LOG(FATAL) << "unknown edge kind";
  return 0;
}

int ErrorSize(const Edge& edge) {
  switch (edge.kind) {
    case EdgeKind::kRelativePose: return TangentSize(edge.type);
    case EdgeKind::kPosePoint: return 3;
    case EdgeKind::kPixel: return 2;
  }
  LOG(FATAL) << "unknown edge kind";
  return 0;
}

}  // namespace csslam
