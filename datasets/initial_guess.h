#ifndef CSSLAM_DATASETS_INITIAL_GUESS_H_
#define CSSLAM_DATASETS_INITIAL_GUESS_H_

#include <string>
#include <vector>

#include "datasets/pose_graph.h"
#include "base/status.h"

namespace csslam {

// Fills every vertex value of `graph` by composing edges from the lowest-id vertex,
// which is placed at the identity: along the odometry chain i -> i+1 (edges between
// consecutive ids, in either direction) when it reaches every vertex, else along a
// breadth-first spanning tree of all edges. `method` receives "odometry" or
// "spanning_tree". Errors when a vertex cannot be reached (names it).
Status InitializeByComposition(PoseGraph* graph, std::string* method);

// Ids of vertices not connected to the lowest-id vertex (empty when connected).
std::vector<Key> UnreachableVertices(const PoseGraph& graph);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_INITIAL_GUESS_H_
