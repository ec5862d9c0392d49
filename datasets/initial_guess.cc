#include "datasets/initial_guess.h"

#include <glog/logging.h>

#include <algorithm>
#include <deque>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "datasets/pose_ops.h"

namespace csslam {
namespace {

// One edge seen from one of its ends: the neighbour and how to reach it.
struct Neighbor {
  int vertex;  // index into the sorted keys
  const Edge* edge;
  bool forward;  // true when the edge goes from this vertex to `vertex`
};

// Dense indices for the sorted vertex ids, so the searches below use vectors.
struct IndexedGraph {
  std::vector<Key> keys;                         // ascending
  std::unordered_map<Key, int> index;            // key -> position in `keys`
  std::vector<std::vector<Neighbor>> adjacency;  // in edge (file) order
};

IndexedGraph BuildIndex(const PoseGraph& graph) {
  IndexedGraph indexed;
  // Every vertex, landmarks included: they connect poses too.
  for (const auto& [key, vertex] : graph.vertices) indexed.keys.push_back(key);
  indexed.index.reserve(indexed.keys.size());
  for (int i = 0; i < static_cast<int>(indexed.keys.size()); ++i) {
    indexed.index.emplace(indexed.keys[i], i);
  }
  indexed.adjacency.resize(indexed.keys.size());
  for (const Edge& edge : graph.edges) {
    const auto from = indexed.index.find(edge.from);
    const auto to = indexed.index.find(edge.to);
    // Edges to vertices the graph does not hold cannot connect anything.
    if (from == indexed.index.end() || to == indexed.index.end()) continue;
    indexed.adjacency[from->second].push_back({to->second, &edge, true});
    indexed.adjacency[to->second].push_back({from->second, &edge, false});
  }
  return indexed;
}

// Breadth-first search from index 0 (the lowest id). `order`, if not null,
// receives (near vertex, neighbour record) for each vertex in the order it was
// first reached.
std::vector<bool> Reach(const IndexedGraph& indexed,
                        std::vector<std::pair<int, Neighbor>>* order) {
  const int n = static_cast<int>(indexed.keys.size());
  std::vector<bool> reached(n, false);
  if (n == 0) return reached;
  std::deque<int> queue = {0};
  reached[0] = true;
  while (!queue.empty()) {
    const int current = queue.front();
    queue.pop_front();
    for (const Neighbor& neighbor : indexed.adjacency[current]) {
      if (reached[neighbor.vertex]) continue;
      reached[neighbor.vertex] = true;
      if (order != nullptr) order->emplace_back(current, neighbor);
      queue.push_back(neighbor.vertex);
    }
  }
  return reached;
}

// The pose of the far end of `neighbor`, given the pose of its near end.
Eigen::VectorXd Propagate(VariableType type, const Eigen::VectorXd& near_pose,
                          const Neighbor& neighbor) {
  const Eigen::VectorXd& m = neighbor.edge->measurement;
  // A measurement is the pose of `to` in the frame of `from`; walking an edge
  // backwards uses its inverse.
  return ComposePoses(type, near_pose,
                      neighbor.forward ? m : InversePose(type, m));
}

}  // namespace

Status InitializeByComposition(PoseGraph* graph, std::string* method) {
  CHECK(graph != nullptr);
  if (graph->vertices.empty()) {
    return Status::Error("cannot initialize a graph without vertices");
  }
  const VariableType type = graph->pose_type();
  const IndexedGraph indexed = BuildIndex(*graph);
  const int n = static_cast<int>(indexed.keys.size());
  for (const Edge& edge : graph->edges) {
    for (const Key end : {edge.from, edge.to}) {
      if (indexed.index.count(end) == 0) {
        return Status::Error("edge " + std::to_string(edge.from) + "->" +
                             std::to_string(edge.to) +
                             " refers to unknown vertex " +
                             std::to_string(end));
      }
    }
  }

  // Values are computed aside and stored only on success, so that a failure
  // leaves the graph as it was.
  std::vector<Eigen::VectorXd> values(n);
  values[0] = IdentityPose(type);

  // Odometry: the first edge (in file order) between each pair of consecutive
  // ids.
  std::vector<const Neighbor*> chain(n > 0 ? n - 1 : 0, nullptr);
  for (int i = 0; i + 1 < n; ++i) {
    for (const Neighbor& neighbor : indexed.adjacency[i]) {
      if (neighbor.vertex == i + 1) {
        chain[i] = &neighbor;
        break;
      }
    }
  }
  const bool odometry =
      std::all_of(chain.begin(), chain.end(),
                  [](const Neighbor* link) { return link != nullptr; });
  if (odometry) {
    for (int i = 0; i + 1 < n; ++i)
      values[i + 1] = Propagate(type, values[i], *chain[i]);
  } else {
    std::vector<std::pair<int, Neighbor>> order;
    const std::vector<bool> reached = Reach(indexed, &order);
    const auto missing = std::find(reached.begin(), reached.end(), false);
    if (missing != reached.end()) {
      const int count =
          static_cast<int>(std::count(reached.begin(), reached.end(), false));
      return Status::Error(
          "vertex " + std::to_string(indexed.keys[missing - reached.begin()]) +
          " is not connected to vertex " + std::to_string(indexed.keys[0]) +
          " (" + std::to_string(count) + " vertices unreachable)");
    }
    for (const auto& [near, neighbor] : order) {
      values[neighbor.vertex] = Propagate(type, values[near], neighbor);
    }
  }

  for (int i = 0; i < n; ++i)
    graph->vertices.at(indexed.keys[i]).value = std::move(values[i]);
  if (method != nullptr) *method = odometry ? "odometry" : "spanning_tree";
  return Status::Ok();
}

std::vector<Key> UnreachableVertices(const PoseGraph& graph) {
  const IndexedGraph indexed = BuildIndex(graph);
  const std::vector<bool> reached = Reach(indexed, nullptr);
  std::vector<Key> unreachable;
  for (size_t i = 0; i < reached.size(); ++i) {
    if (!reached[i]) unreachable.push_back(indexed.keys[i]);
  }
  return unreachable;
}

}  // namespace csslam
