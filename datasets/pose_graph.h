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

// What a measurement is (and which g2o line carries it).
enum class EdgeKind {
  // EDGE_SE2 / EDGE_SE3:QUAT: the pose of `to` in the frame of pose `from`, in the
  // poses' ambient coordinates; information in g2o's (translation, rotation) order.
  kRelativePose,
  // EDGE_SE3_TRACKXYZ: landmark `to` in the sensor frame of pose `from` (x, y, z;
  // a stereo or depth front end's 3D observation), 3x3 information.
  kPosePoint,
  // EDGE_SE3_XYZ_PIXEL (csslam's, g2o's slam3d has no monocular pixel edge): the pixel
  // (u, v) of landmark `to` in a pinhole camera at pose `from`, 2x2 information.
  kPixel,
};

// One measurement between `from` (always a pose) and `to` (a pose or a landmark).
struct Edge {
  std::int64_t id = -1;  // position in its file (unique within a graph)
  Key from = 0;
  Key to = 0;
  VariableType type = VariableType::kPose2;  // the type of pose `from`
  EdgeKind kind = EdgeKind::kRelativePose;
  Eigen::VectorXd measurement;
  Eigen::MatrixXd information;
  // kPosePoint, kPixel: the sensor's pose in the body frame, [x y z qx qy qz qw];
  // empty means identity (sensor frame = body frame).
  Eigen::VectorXd sensor_offset;
  // kPixel: pinhole intrinsics [fx, fy, cx, cy] in pixels.
  Eigen::VectorXd intrinsics;
};

// The g2o measurement size and information size of an edge's kind.
int MeasurementSize(const Edge& edge);
int ErrorSize(const Edge& edge);

// A pose graph as read from a g2o file: vertices (poses and landmarks) ordered by id,
// edges in file order.
struct PoseGraph {
  std::map<Key, Vertex> vertices;
  std::vector<Edge> edges;
  std::set<Key> fixed;  // g2o FIX lines

  // The type of the graph's poses (all poses of a graph share one). Requires a pose.
  VariableType pose_type() const;
  // Pose ids in ascending order: the order in which poses arrive as steps. Landmarks
  // are not listed: they arrive with their first observation.
  std::vector<Key> OrderedKeys() const;
  int NumPoses() const;
  int NumLandmarks() const;
  // The first `num_poses` poses in id order, the landmarks they observe, the edges
  // and FIX lines among them: the graph as it stands after that many poses.
  PoseGraph Prefix(int num_poses) const;
};

}  // namespace csslam

#endif  // CSSLAM_DATASETS_POSE_GRAPH_H_
