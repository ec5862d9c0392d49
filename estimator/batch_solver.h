#ifndef CSSLAM_ESTIMATOR_BATCH_SOLVER_H_
#define CSSLAM_ESTIMATOR_BATCH_SOLVER_H_

#include <map>
#include <string>

#include <ceres/solver.h>

#include "datasets/pose_graph.h"
#include "datasets/step_stream.h"
#include "estimator/graph_problem.h"

namespace csslam {

struct BatchSolverOptions {
  int max_iterations = 500;         ///< Levenberg-Marquardt iterations per Solve()
  // Tight by default: the batch solution is the reference everything is scored
  // against, and on flat costs (parking-garage) Ceres' defaults stop far too early.
  double function_tolerance = 1e-14;   ///< relative cost decrease
  double gradient_tolerance = 1e-12;   ///< max-norm of the projected gradient
  double parameter_tolerance = 1e-12;  ///< relative step size
  // Ceres' default, for a cold solve from odometry. Warm-started solves (the pseudo
  // ground truth's, one per step) start near the optimum and do better near
  // Gauss-Newton: from 1e4 LM creeps along flat directions (PseudoGroundTruthOptions).
  double initial_trust_region_radius = 1e4;
  int num_threads = 1;
  bool verbose = false;  ///< Ceres' per-iteration log

  bool IsValid(std::string* error) const;
  // Sparse normal Cholesky on SuiteSparse (CHOLMOD), as the issue asks.
  ceres::Solver::Options ToCeres() const;
};

struct BatchSolverSummary {
  double initial_cost = 0.0;  ///< ½ Σ‖U e‖² before the solve
  double final_cost = 0.0;
  int iterations = 0;         ///< successful + unsuccessful steps
  double solve_time_s = 0.0;
  bool usable = false;        ///< Ceres' IsSolutionUsable()
  std::string termination;    ///< Ceres' termination message

  std::string BriefReport() const;
};

// Batch Levenberg-Marquardt over a whole pose graph, and its incremental use: add a
// step's poses and edges, re-solve warm-started from the previous optimum. The gauge
// is fixed by holding the first pose added (and any FIX vertex) constant.
class BatchSolver {
 public:
  explicit BatchSolver(const BatchSolverOptions& options);

  // Adds a pose; the first one becomes the gauge.
  void AddPose(Key key, VariableType type, const Eigen::VectorXd& value);
  void AddEdge(const Edge& edge) { problem_.AddEdge(edge); }
  // Adds a step: new poses initialized by composing from the current estimates.
  void AddStep(const Step& step, VariableType type);
  void SetFixed(Key key) { problem_.SetConstant(key, true); }

  BatchSolverSummary Solve();

  const GraphProblem& problem() const { return problem_; }
  const Eigen::VectorXd& Value(Key key) const { return problem_.Value(key); }

 private:
  const BatchSolverOptions options_;
  GraphProblem problem_;
};

// Solves a whole graph from its vertex values; `solution` (if not null) receives the
// graph with optimized values.
BatchSolverSummary SolvePoseGraph(const PoseGraph& graph,
                                  const BatchSolverOptions& options,
                                  PoseGraph* solution);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_BATCH_SOLVER_H_
