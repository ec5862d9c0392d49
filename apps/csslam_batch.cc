// csslam_batch: batch-solves a g2o pose graph (gauge: first pose held constant).

#include <fstream>
#include <iostream>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/json_writer.h"
#include "apps/leftover_arguments.h"
#include "datasets/g2o_io.h"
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

namespace csslam {
namespace {

int Run() {
  G2oReadOptions read_options;
  read_options.repair_information = FLAGS_repair_information;
  PoseGraph graph;
  G2oReadSummary read_summary;
  const Status read = ReadG2o(FLAGS_dataset, read_options, &graph, &read_summary);
  if (!read.ok()) {
    std::cerr << "csslam_batch: " << read.message() << "\n";
    return 1;
  }
  std::cout << FLAGS_dataset << ": " << graph.NumPoses() << " "
            << VariableTypeName(graph.pose_type()) << " poses, " << graph.edges.size()
            << " edges, initial values from " << read_summary.initialization;
  if (read_summary.repaired_informations > 0) {
    std::cout << ", " << read_summary.repaired_informations
              << " information matrices repaired";
  }
  std::cout << "\n";

  BatchSolverOptions options;
  options.max_iterations = FLAGS_max_iterations;
  options.function_tolerance = FLAGS_function_tolerance;
  options.gradient_tolerance = FLAGS_gradient_tolerance;
  options.parameter_tolerance = FLAGS_parameter_tolerance;
  options.verbose = FLAGS_verbose;
  std::string error;
  if (!options.IsValid(&error)) {
    std::cerr << "csslam_batch: " << error << "\n";
    return 2;
  }
  PoseGraph solution;
  const BatchSolverSummary summary = SolvePoseGraph(graph, options, &solution);
  std::cout << summary.BriefReport() << "\n";
  if (!summary.usable) {
    std::cerr << "csslam_batch: solver failed: " << summary.termination << "\n";
    return 1;
  }

  if (!FLAGS_output_g2o.empty()) {
    const Status s = WriteG2o(solution, FLAGS_output_g2o);
    if (!s.ok()) {
      std::cerr << "csslam_batch: " << s.message() << "\n";
      return 1;
    }
  }
  if (!FLAGS_output_tum.empty()) {
    std::vector<TimedPose> trajectory;
    for (const auto& [key, vertex] : solution.vertices) {
      trajectory.push_back({static_cast<double>(key), vertex.value});
    }
    const Status s = WriteTum(FLAGS_output_tum, solution.pose_type(), trajectory);
    if (!s.ok()) {
      std::cerr << "csslam_batch: " << s.message() << "\n";
      return 1;
    }
  }
  if (!FLAGS_output_json.empty()) {
    std::ofstream out(FLAGS_output_json);
    if (!out) {
      std::cerr << "csslam_batch: cannot open " << FLAGS_output_json << "\n";
      return 1;
    }
    JsonWriter json(&out);
    json.BeginObject()
        .Field("dataset", FLAGS_dataset)
        .Field("poses", graph.NumPoses())
        .Field("edges", static_cast<int>(graph.edges.size()))
        .Field("initial_cost", summary.initial_cost)
        .Field("final_cost", summary.final_cost)
        .Field("iterations", summary.iterations)
        .Field("solve_time_s", summary.solve_time_s)
        .Field("repaired_informations", read_summary.repaired_informations)
        .Field("initialization", read_summary.initialization)
        .EndObject();
    out << "\n";
  }
  return 0;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "Batch-solves a g2o pose graph.\n"
      "  csslam_batch --dataset=FILE [--output_g2o=FILE] [--output_tum=FILE] "
      "[--output_json=FILE]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  google::InitGoogleLogging(argv[0]);
  FLAGS_logtostderr = true;
  if (const int usage = csslam::RefuseLeftoverArguments("csslam_batch", argc, argv)) return usage;
  return csslam::Run();
}
