// csslam_run: one configuration on one dataset in the simulated runtime.

#include <fstream>
#include <iostream>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/experiment_io.h"
#include "apps/leftover_arguments.h"
#include "offload/experiment.h"

DEFINE_string(dataset, CSSLAM_DATA_DIR "/manhattan.g2o", "g2o pose graph to replay");
DEFINE_string(config, "temporal",
              "fixed-lag, baseline, temporal or spatial (+s, +s:gp, +s:clt, +lc)");
DEFINE_int32(separator_size, 300, "W: separators per summary and the device window");
DEFINE_int32(poses_per_step, 10, "poses arriving per step");
DEFINE_double(step_period_s, 0.02, "time between steps (s)");
DEFINE_double(comm_lag_s, 0.01, "link lag each way (s)");
DEFINE_string(server_time, "measured",
              "server time per cycle: measured, fixed:SECONDS (the back end; packages "
              "then take no time), or trace:FILE (the cycle and package times a "
              "csslam_device run recorded in its DEVICE_ID_server_times.csv)");
DEFINE_int32(max_steps, 0, "replay only this many steps (0: all)");
DEFINE_int32(device_iterations, 10, "device Levenberg-Marquardt iterations per step");
DEFINE_bool(device_condense_core, true,
            "ablation: false solves the device's whole window every step instead of "
            "the live part with the summary's core frozen and condensed");
DEFINE_bool(device_recenter_inline, false,
            "only recenter the device's core inside a step's solve (the full "
            "relinearization after the answer): a lower p99 for a few percent of error");
DEFINE_double(device_prior_floor, csslam::DeviceOptions().summary_prior_floor,
              "floor of a summary prior's eigenvalues, scaled to a unit diagonal, on "
              "the directions with information (0: as sent)");
DEFINE_int32(server_iterations, 20, "server Levenberg-Marquardt iterations per cycle");
DEFINE_double(server_function_tolerance, 1e-10,
              "server solver's relative cost-change tolerance per cycle");
DEFINE_bool(marginal_linear_term, true,
            "ablation: false drops the marginal's linear term g from summaries");
DEFINE_bool(sparse_linear_term, true,
            "ablation: false centres sparsified pieces at the server's estimate");
DEFINE_string(runtime, "simulated",
              "simulated (virtual clock, deterministic) or threaded (two threads, real "
              "clock, measured server time)");
DEFINE_double(realtime_factor, 1.0, "threaded runtime: replay speed-up over real time");
DEFINE_string(output_json, "", "write the metrics here (JSON contract)");
DEFINE_string(trajectory_dir, "",
              "write per-step CSV and TUM trajectories (device, ground truth, server) here");
DEFINE_string(cache_dir, "", "pseudo-ground-truth cache (default ~/.cache/csslam)");
DEFINE_bool(repair_information, false,
            "repair non-positive-definite information matrices instead of refusing");

namespace csslam {
namespace {

int Run() {
  Configuration configuration;
  Status status = ParseConfiguration(FLAGS_config, &configuration);
  if (!status.ok()) {
    std::cerr << "csslam_run: " << status.message() << "\n";
    return 2;
  }
  ExperimentOptions options;
  options.separator_size = FLAGS_separator_size;
  options.device.iterations_per_step = FLAGS_device_iterations;
  options.device.condense_core = FLAGS_device_condense_core;
  if (FLAGS_device_recenter_inline) {
    options.device.inline_relinearization = InlineRelinearization::kRecenter;
  }
  options.device.summary_prior_floor = FLAGS_device_prior_floor;
  options.server.max_iterations = FLAGS_server_iterations;
  options.server.function_tolerance = FLAGS_server_function_tolerance;
  options.server.include_linear_term = FLAGS_marginal_linear_term;
  options.server.sparse_linear_term = FLAGS_sparse_linear_term;
  options.simulation.step_period_s = FLAGS_step_period_s;
  options.simulation.comm_lag_s = FLAGS_comm_lag_s;
  if (FLAGS_runtime != "simulated" && FLAGS_runtime != "threaded") {
    std::cerr << "csslam_run: --runtime must be simulated or threaded, got '" << FLAGS_runtime
              << "'\n";
    return 2;
  }
  options.threaded = FLAGS_runtime == "threaded";
  options.realtime_factor = FLAGS_realtime_factor;
  status = ParseServerTime(FLAGS_server_time, &options.simulation);
  if (!status.ok()) {
    std::cerr << "csslam_run: " << status.message() << "\n";
    return 2;
  }
  LoadedDataset dataset;
  std::cerr << "loading " << FLAGS_dataset << " and its pseudo ground truth...\n";
  status = LoadDataset(FLAGS_dataset, FLAGS_poses_per_step, FLAGS_max_steps,
                       FLAGS_repair_information,
                       FLAGS_cache_dir.empty() ? DefaultCacheDir() : FLAGS_cache_dir,
                       &dataset);
  if (!status.ok()) {
    std::cerr << "csslam_run: " << status.message() << "\n";
    return 1;
  }
  RunMetrics metrics;
  SimulationResult result;
  const auto progress = [&](int step, int total) {
    if (step % 10 == 9 || step + 1 == total) {
      std::cerr << "\r" << FLAGS_config << ": step " << step + 1 << "/" << total
                << std::flush;
    }
  };
  status = RunExperiment(dataset.graph.pose_type(), dataset.steps, dataset.ground_truth,
                         configuration, options, progress, &metrics, &result);
  std::cerr << "\n";
  if (!status.ok()) {
    std::cerr << "csslam_run: " << status.message() << "\n";
    return 2;
  }
  std::printf("%-16s transl %.4f m  rot %.5f rad  server %.4f s  floats %.0f  "
              "applied %d rejected %d\n",
              FLAGS_config.c_str(), metrics.translation_error_m.mean,
              metrics.rotation_error_rad.mean, metrics.server_time_s.mean,
              metrics.message_floats_mean, metrics.summaries_applied,
              metrics.summaries_rejected);
  if (!FLAGS_trajectory_dir.empty()) {
    status = WriteTrajectories(FLAGS_trajectory_dir, FLAGS_config,
                               dataset.graph.pose_type(), FLAGS_step_period_s, metrics,
                               result.server_estimate);
    if (!status.ok()) {
      std::cerr << "csslam_run: " << status.message() << "\n";
      return 1;
    }
  }
  if (!FLAGS_output_json.empty()) {
    status = WriteExperimentJson(FLAGS_output_json, FLAGS_dataset, dataset,
                                 {{FLAGS_config, &metrics}});
    if (!status.ok()) {
      std::cerr << "csslam_run: " << status.message() << "\n";
      return 1;
    }
  }
  return 0;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "Replays a dataset through one client-server configuration (simulated runtime).\n"
      "  csslam_run --dataset=FILE --config=temporal [--output_json=FILE]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  google::InitGoogleLogging(argv[0]);
  FLAGS_logtostderr = true;
  if (const int usage = csslam::RefuseLeftoverArguments("csslam_run", argc, argv)) return usage;
  return csslam::Run();
}
