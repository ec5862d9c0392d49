#ifndef CSSLAM_DATASETS_POSE_GRAPH_H_
#define CSSLAM_DATASETS_POSE_GRAPH_H_

#include <cstdint>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "factors/variable_type.h"

namespace csslam {

// Stable integer identity of a variable (a g2o vertex id). Never an address.
using Key = std::int64_t;

struct Vertex {
  VariableType type = VariableType::kPose2;
  Eigen::VectorXd value;
};

// A relative-pose measurement from pose `from` to pose `to`, in the same ambient
// coordinates as the poses (the pose of `to` in the frame of `from`). The information
// matrix is in g2o's order (translation, then rotation) on the error of DESIGN.md.
struct Edge {
  std::int64_t id = -1;  // position in its file (unique within a graph)
  Key from = 0;
  Key to = 0;
  VariableType type = VariableType::kPose2;
  Eigen::VectorXd measurement;
  Eigen::MatrixXd information;
};

// A pose graph as read from a g2o file: vertices ordered by id, edges in file order.
struct PoseGraph {
  std::map<Key, Vertex> vertices;
  std::vector<Edge> edges;
  std::set<Key> fixed;  // g2o FIX lines

  // The type of the graph's poses (all poses of a graph share one). Requires a vertex.
  VariableType pose_type() const;
  // Vertex ids in ascending order: the order in which poses arrive as steps.
  std::vector<Key> OrderedKeys() const;
  int NumPoses() const { return static_cast<int>(vertices.size()); }
  // The first `num_poses` vertices in id order, the edges and FIX lines among them:
  // the graph as it stands after that many poses of the stream.
  PoseGraph Prefix(int num_poses) const;
};

}  // namespace csslam

#endif  // CSSLAM_DATASETS_POSE_GRAPH_H_
