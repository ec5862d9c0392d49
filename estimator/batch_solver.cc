#include "estimator/batch_solver.h"

#include <cmath>
#include <sstream>

#include <glog/logging.h>

#include "estimator/initial_values.h"

namespace csslam {

bool BatchSolverOptions::IsValid(std::string* error) const {
  if (max_iterations < 0) {
    *error = "max_iterations must be >= 0";
    return false;
  }
  if (!(function_tolerance >= 0) || !(gradient_tolerance >= 0) ||
      !(parameter_tolerance >= 0)) {
    *error = "tolerances must be >= 0";
    return false;
  }
  if (!(initial_trust_region_radius > 0) || !std::isfinite(initial_trust_region_radius)) {
    *error = "initial_trust_region_radius must be finite and > 0";
    return false;
  }
  if (num_threads < 1) {
    *error = "num_threads must be >= 1";
    return false;
  }
  return true;
}

ceres::Solver::Options BatchSolverOptions::ToCeres() const {
  ceres::Solver::Options o = SparseSolverOptions(max_iterations, function_tolerance,
                                                 gradient_tolerance, parameter_tolerance);
  o.num_threads = num_threads;
  o.initial_trust_region_radius = initial_trust_region_radius;
  o.minimizer_progress_to_stdout = verbose;
  o.logging_type = verbose ? ceres::PER_MINIMIZER_ITERATION : ceres::SILENT;
  return o;
}

std::string BatchSolverSummary::BriefReport() const {
  std::ostringstream out;
  out.precision(10);
  out << "cost " << initial_cost << " -> " << final_cost << " in " << iterations
      << " iterations, " << solve_time_s << " s (" << termination << ")";
  return out.str();
}

BatchSolver::BatchSolver(const BatchSolverOptions& options) : options_(options) {
  std::string error;
  CHECK(options_.IsValid(&error)) << error;
}

void BatchSolver::AddPose(Key key, VariableType type, const Eigen::VectorXd& value) {
  // The gauge: the first pose (a landmark cannot fix the rotation), as AddStep's.
  const bool has_gauge = problem_.NumPoses() > 0;
  problem_.AddVariable(key, type, value);
  if (!has_gauge && IsPose(type)) problem_.SetConstant(key, true);
}

void BatchSolver::AddStep(const Step& step, VariableType type) {
  csslam::AddStep(step, type, &problem_);
}

BatchSolverSummary BatchSolver::Solve() {
  ceres::Solver::Summary ceres_summary;
  problem_.Solve(options_.ToCeres(), &ceres_summary);
  BatchSolverSummary summary;
  summary.initial_cost = ceres_summary.initial_cost;
  summary.final_cost = ceres_summary.final_cost;
  summary.iterations =
      ceres_summary.num_successful_steps + ceres_summary.num_unsuccessful_steps;
  summary.solve_time_s = ceres_summary.total_time_in_seconds;
  summary.usable = ceres_summary.IsSolutionUsable();
  summary.termination = ceres_summary.message;
  return summary;
}

BatchSolverSummary SolvePoseGraph(const PoseGraph& graph,
                                  const BatchSolverOptions& options,
                                  PoseGraph* solution) {
  BatchSolver solver(options);
  for (const auto& [key, vertex] : graph.vertices) {
    solver.AddPose(key, vertex.type, vertex.value);
  }
  for (const Key key : graph.fixed) solver.SetFixed(key);
  for (const Edge& edge : graph.edges) solver.AddEdge(edge);
  const BatchSolverSummary summary = solver.Solve();
  if (solution != nullptr) {
    *solution = graph;
    for (auto& [key, vertex] : solution->vertices) vertex.value = solver.Value(key);
  }
  return summary;
}

}  // namespace csslam
