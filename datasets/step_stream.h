#ifndef CSSLAM_DATASETS_STEP_STREAM_H_
#define CSSLAM_DATASETS_STEP_STREAM_H_

#include <map>
#include <vector>

#include "datasets/pose_graph.h"

namespace csslam {

// One arrival of sensor data (docs/concepts.md, "Step"): step k brings the poses of ranks
// [k·N, (k+1)·N) in id order, the landmarks they are the first to observe, and every
// edge whose endpoints have then all arrived (and had not all arrived before).
struct Step {
  int index = 0;
  std::vector<Key> new_poses;      // ascending id
  std::vector<Edge> edges;         // in file order
  // The file's values of the new poses: only a fallback for an initial guess when
  // no edge links a new pose to a known one (estimates are composed from odometry).
  std::vector<Eigen::VectorXd> file_values;
  // Landmarks first observed in this step (by an edge from one of its poses), with
  // their file values (a fallback, as for poses).
  std::vector<Key> new_landmarks;  // ascending id
  std::vector<Eigen::VectorXd> landmark_file_values;
};

// Cuts `graph` into steps of `poses_per_step` poses (the last may be shorter).
std::vector<Step> MakeSteps(const PoseGraph& graph, int poses_per_step);

// The stream's clock: when each pose was observed. Step k arrives at k·step_period_s
// and its n poses are spread evenly over its period (the j-th at
// (k + j/n)·step_period_s), so that no two poses share a timestamp. Every trajectory
// file stamps a pose with this time, so that tools such as evo pair them exactly.
std::map<Key, double> PoseTimes(const std::vector<Step>& steps, double step_period_s);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_STEP_STREAM_H_
