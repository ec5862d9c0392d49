// csslam_batch: batch-solves a g2o pose graph (gauge: first pose held constant).

#include <iostream>
#include <map>

#include <gflags/gflags.h>

#include "apps/flag_checks.h"
#include "apps/output_file.h"
#include "apps/tool.h"
#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "datasets/tum_io.h"
#include "estimator/batch_solver.h"

DEFINE_string(dataset, CSSLAM_DATA_DIR "/manhattan.g2o", "g2o file to solve");
DEFINE_string(output_g2o, "", "write the optimized graph here (g2o)");
DEFINE_string(output_tum, "", "write the optimized trajectory here (TUM format)");
DEFINE_string(output_json, "", "write the solve summary here (JSON contract)");
DEFINE_bool(repair_information, false,
            "repair information matrices that are not positive definite to the nearest "
            "positive-definite matrix instead of refusing the file");
DEFINE_int32(max_iterations, 500, "Levenberg-Marquardt iterations");
DEFINE_double(function_tolerance, 1e-14, "relative cost decrease to stop at");
DEFINE_double(gradient_tolerance, 1e-12, "max-norm of the gradient to stop at");
DEFINE_double(parameter_tolerance, 1e-12, "relative step size to stop at");
DEFINE_bool(verbose, false, "print Ceres' per-iteration progress");
DEFINE_int32(poses_per_step, 10,
             "poses per step of the stream clock that stamps --output_tum (as csslam_run's "
             "trajectory files, so that the two pair on identical timestamps)");
DEFINE_double(step_period_s, 0.02, "step period of that clock (s)");

namespace csslam {
namespace {

int Run() {
  FlagChecks checks;
  checks.InputFile("dataset", FLAGS_dataset)
      .Int("max_iterations", FLAGS_max_iterations, 0, 1000000)
      .Real("function_tolerance", FLAGS_function_tolerance, 0.0, 1.0)
      .Real("gradient_tolerance", FLAGS_gradient_tolerance, 0.0, 1e30)
      .Real("parameter_tolerance", FLAGS_parameter_tolerance, 0.0, 1.0)
      .Int("poses_per_step", FLAGS_poses_per_step, 1, 1000000)
      .Real("step_period_s", FLAGS_step_period_s, 0.0, 3600.0, /*above_min=*/true)
      .OutputFile("output_g2o", FLAGS_output_g2o)
      .OutputFile("output_tum", FLAGS_output_tum)
      .OutputFile("output_json", FLAGS_output_json);
  if (!checks.ok()) return checks.Report();
  BatchSolverOptions options;
  options.max_iterations = FLAGS_max_iterations;
  options.function_tolerance = FLAGS_function_tolerance;
  options.gradient_tolerance = FLAGS_gradient_tolerance;
  options.parameter_tolerance = FLAGS_parameter_tolerance;
  options.verbose = FLAGS_verbose;
  std::string error;
  if (!options.IsValid(&error)) return Fail(error, kExitUsage);

  G2oReadOptions read_options;
  read_options.repair_information = FLAGS_repair_information;
  PoseGraph graph;
  G2oReadSummary read_summary;
  const Status read = ReadG2o(FLAGS_dataset, read_options, &graph, &read_summary);
  if (!read.ok()) return Fail(read.message(), kExitFailure);
  std::cout << FLAGS_dataset << ": " << graph.NumPoses() << " "
            << VariableTypeName(graph.pose_type()) << " poses, " << graph.edges.size()
            << " edges, initial values from " << read_summary.initialization;
  if (read_summary.repaired_informations > 0) {
    std::cout << ", " << read_summary.repaired_informations
              << " information matrices repaired";
  }
  std::cout << "\n";

  PoseGraph solution;
  const BatchSolverSummary summary = SolvePoseGraph(graph, options, &solution);
  std::cout << summary.BriefReport() << "\n";
  if (!summary.usable) return Fail("solver failed: " + summary.termination, kExitFailure);

  if (!FLAGS_output_g2o.empty()) {
    const Status s = WriteOutputFile(FLAGS_output_g2o, G2oToString(solution));
    if (!s.ok()) return Fail(s.message(), kExitFailure);
  }
  if (!FLAGS_output_tum.empty()) {
    // Stamped on the stream's clock (PoseTimes), as csslam_run's trajectory files.
    const std::map<Key, double> times =
        PoseTimes(MakeSteps(solution, FLAGS_poses_per_step), FLAGS_step_period_s);
    std::vector<TimedPose> trajectory;
    for (const auto& [key, vertex] : solution.vertices) {
      const auto time = times.find(key);
      if (time != times.end()) trajectory.push_back({time->second, vertex.value});
    }
    const Status s = WriteOutputFile(FLAGS_output_tum, TumText(solution.pose_type(), trajectory));
    if (!s.ok()) return Fail(s.message(), kExitFailure);
  }
  if (!FLAGS_output_json.empty()) {
    nlohmann::ordered_json json;
    json["dataset"] = FLAGS_dataset;
    json["poses"] = graph.NumPoses();
    json["edges"] = graph.edges.size();
    json["initial_cost"] = summary.initial_cost;
    json["final_cost"] = summary.final_cost;
    json["iterations"] = summary.iterations;
    json["solve_time_s"] = summary.solve_time_s;
    json["repaired_informations"] = read_summary.repaired_informations;
    json["initialization"] = read_summary.initialization;
    json["settings"] = FlagSettingsJson();
    const Status s = WriteJsonFile(FLAGS_output_json, json);
    if (!s.ok()) return Fail(s.message(), kExitFailure);
  }
  return kExitSuccess;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  const int code = csslam::InitTool(
      "csslam_batch",
      "batch-solves a g2o pose graph.\n"
      "  csslam_batch --dataset=FILE [--output_g2o=FILE] [--output_tum=FILE] "
      "[--output_json=FILE]",
      &argc, &argv);
  if (code >= 0) return code;
  return csslam::Run();
}
