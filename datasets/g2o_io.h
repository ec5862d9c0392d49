#ifndef CSSLAM_DATASETS_G2O_IO_H_
#define CSSLAM_DATASETS_G2O_IO_H_

#include <string>

#include "datasets/pose_graph.h"
#include "datasets/status.h"

namespace csslam {

struct G2oReadOptions {
  // Information matrices that are not symmetric positive definite are refused by
  // default. When true, a symmetric but indefinite (or semi-definite) one is repaired
  // to the nearest positive-definite matrix (eigenvalues clamped up to
  // `repair_min_eigenvalue` times the largest) and counted in the summary.
  bool repair_information = false;
  double repair_min_eigenvalue = 1e-6;
  // |‖q‖ − 1| above this is an error; below it the quaternion is normalized.
  double quaternion_norm_tolerance = 1e-3;
  // Relative asymmetry tolerated in an information matrix's stored upper triangle is
  // moot (g2o stores only the upper triangle); kept for full-matrix formats.
};

struct G2oReadSummary {
  int vertices = 0;
  int edges = 0;
  int fixed = 0;
  int repaired_informations = 0;
  // How initial values were obtained: "file" (VERTEX lines), "odometry" (composing
  // i -> i+1 edges), or "spanning_tree" (breadth-first over the edges).
  std::string initialization;
};

// Reads a g2o file with VERTEX_SE2, EDGE_SE2, VERTEX_SE3:QUAT, EDGE_SE3:QUAT and FIX
// lines. Errors name the file, the line number and what is wrong; on error `graph`
// is left empty. Never crashes on malformed input.
Status ReadG2o(const std::string& path, const G2oReadOptions& options,
               PoseGraph* graph, G2oReadSummary* summary = nullptr);
// The same on in-memory text; `name` stands for the file name in messages.
Status ReadG2oFromString(const std::string& text, const std::string& name,
                         const G2oReadOptions& options, PoseGraph* graph,
                         G2oReadSummary* summary = nullptr);

// Writes `graph` as g2o text with full double precision (round-trips exactly).
std::string G2oToString(const PoseGraph& graph);
Status WriteG2o(const PoseGraph& graph, const std::string& path);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_G2O_IO_H_
