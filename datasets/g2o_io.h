#ifndef CSSLAM_DATASETS_G2O_IO_H_
#define CSSLAM_DATASETS_G2O_IO_H_

#include <string>

#include "datasets/pose_graph.h"
#include "base/status.h"

namespace csslam {

struct G2oReadOptions {
  // Information matrices (built symmetric from g2o's upper triangle) that are
  // not positive definite -- smallest eigenvalue at most 1e-12 times the
  // largest -- are refused by default. When true, one with a positive largest
  // eigenvalue is repaired to the nearest positive-definite matrix (eigenvalues
  // clamped up to `repair_min_eigenvalue` times the largest, in (0, 1]) and
  // counted in the summary; one without a positive eigenvalue is still refused.
  // Command-line flag: --repair_information.
  bool repair_information = false;
  double repair_min_eigenvalue = 1e-6;
  // |‖q‖ − 1| above this is an error; below it the quaternion is normalized.
  double quaternion_norm_tolerance = 1e-3;
};

struct G2oReadSummary {
  int vertices = 0;
  int edges = 0;
  int fixed = 0;
  int repaired_informations = 0;
  // How initial values were obtained: "file" (VERTEX lines), "odometry"
  // (composing i -> i+1 edges), or "spanning_tree" (breadth-first over the
  // edges).
  std::string initialization;
};

// Reads a g2o file with VERTEX_SE2, EDGE_SE2, VERTEX_SE3:QUAT, EDGE_SE3:QUAT
// and FIX lines ('#' comment and blank lines are skipped; any other tag is an
// error). Ids need not start at 0 nor be contiguous. A file without VERTEX
// lines takes the ids its edges use, valued by InitializeByComposition
// (datasets/initial_guess.h). The graph must be connected. Errors name the
// file, the line number and what is wrong; on error `graph` is left empty.
// Never crashes on malformed input.
Status ReadG2o(const std::string& path, const G2oReadOptions& options,
               PoseGraph* graph, G2oReadSummary* summary = nullptr);
// The same on in-memory text; `name` stands for the file name in messages.
Status ReadG2oFromString(const std::string& text, const std::string& name,
                         const G2oReadOptions& options, PoseGraph* graph,
                         G2oReadSummary* summary = nullptr);

// Writes `graph` as g2o text: VERTEX lines by ascending id, EDGE lines in
// order, then one FIX line per fixed id. Each double is printed as the shortest
// text that reads back to exactly the same value, so reading the output
// reproduces the graph.
std::string G2oToString(const PoseGraph& graph);
Status WriteG2o(const PoseGraph& graph, const std::string& path);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_G2O_IO_H_
