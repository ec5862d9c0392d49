#ifndef CSSLAM_ESTIMATOR_PSEUDO_GROUND_TRUTH_H_
#define CSSLAM_ESTIMATOR_PSEUDO_GROUND_TRUTH_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "datasets/pose_graph.h"
#include "base/status.h"
#include "estimator/kept_system_solver.h"

namespace csslam {

// The reference every configuration is scored against (docs/output_contract.md): at
// step k, the batch optimum of all measurements arrived up to step k, solved
// warm-started from step k-1's optimum to tight tolerance.
struct PseudoGroundTruthOptions {
  // Each step's solve is the server's Levenberg-Marquardt (KeptSystemSolver: the layout
  // and symbolic analysis kept as the problem grows, exact costs and gradients), to the
  // batch solver's tight tolerances, from the last step's optimum and near Gauss-Newton
  // (a large initial radius; rejected steps still shrink it), as the server's cycles.
  // Why not a Ceres solve per step: it rebuilds its program and ordering every step
  // (bench/RESULTS.md, "The pseudo ground truth on the kept system").
  PseudoGroundTruthOptions() {
    solver.max_iterations = 500;
    solver.function_tolerance = 1e-14;
    solver.gradient_tolerance = 1e-12;
    solver.parameter_tolerance = 1e-12;
    solver.initial_trust_region_radius = 1e12;
  }

  int poses_per_step = 10;
  KeptSystemSolverOptions solver;
  // When not empty, results are cached there under a key of the graph's content,
  // the step size and the solver tolerances; a changed input makes a new key.
  std::string cache_dir;
};

struct PseudoGroundTruth {
  int poses_per_step = 0;
  VariableType type = VariableType::kPose2;
  // Per step: the optimum's values of that step's new poses, in id order.
  std::vector<std::map<Key, Eigen::VectorXd>> new_pose_values;
  // The optimum after the last step, every pose.
  std::map<Key, Eigen::VectorXd> final_values;
  double compute_time_s = 0.0;  ///< 0 when loaded from the cache
  bool from_cache = false;
};

// Computes (or loads from the cache) the pseudo ground truth of `graph`.
Status ComputePseudoGroundTruth(const PoseGraph& graph,
                                const PseudoGroundTruthOptions& options,
                                PseudoGroundTruth* result);

// The cache key: a hash of the graph's canonical g2o text, the step size and the
// solver tolerances.
std::string PseudoGroundTruthCacheKey(const PoseGraph& graph,
                                      const PseudoGroundTruthOptions& options);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_PSEUDO_GROUND_TRUTH_H_
