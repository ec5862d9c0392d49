#include "apps/experiment_flags.h"

DEFINE_string(dataset, CSSLAM_DATA_DIR "/manhattan.g2o", "g2o pose graph to replay");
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
DEFINE_bool(progress, true, "show progress on stderr");
DEFINE_double(progress_period_s, 5.0,
              "when stderr is not a terminal: seconds between progress lines (0: a line "
              "every step)");
DEFINE_string(ground_truth, "",
              "g2o file of the true poses (csslam_generate --ground_truth_output): also "
              "score each step's answer against them (JSON, CSV, table)");

namespace csslam {

void CheckExperimentFlags(FlagChecks* checks, ExperimentOptions* options) {
  checks->InputFile("dataset", FLAGS_dataset)
      .InputFile("ground_truth", FLAGS_ground_truth)
      .Int("separator_size", FLAGS_separator_size, 1, 100000)
      .Int("poses_per_step", FLAGS_poses_per_step, 1, 1000000)
      .Real("step_period_s", FLAGS_step_period_s, 0.0, 3600.0, /*above_min=*/true)
      .Real("comm_lag_s", FLAGS_comm_lag_s, 0.0, 3600.0)
      .Int("max_steps", FLAGS_max_steps, 0, 100000000)
      .Int("device_iterations", FLAGS_device_iterations, 1, 10000)
      .Real("device_prior_floor", FLAGS_device_prior_floor, 0.0, 1.0)
      .Int("server_iterations", FLAGS_server_iterations, 1, 10000)
      .Real("server_function_tolerance", FLAGS_server_function_tolerance, 0.0, 1.0)
      .OneOf("runtime", FLAGS_runtime, {"simulated", "threaded"})
      .Real("realtime_factor", FLAGS_realtime_factor, 0.0, 1e6, /*above_min=*/true)
      .Real("progress_period_s", FLAGS_progress_period_s, 0.0, 1e6)
      .OutputFile("output_json", FLAGS_output_json)
      .OutputDir("trajectory_dir", FLAGS_trajectory_dir);
  const Status server_time = ParseServerTime(FLAGS_server_time, &options->simulation);
  checks->Require(server_time.ok(), server_time.message());
  options->separator_size = FLAGS_separator_size;
  options->device.iterations_per_step = FLAGS_device_iterations;
  options->device.condense_core = FLAGS_device_condense_core;
  options->device.summary_prior_floor = FLAGS_device_prior_floor;
  options->server.max_iterations = FLAGS_server_iterations;
  options->server.function_tolerance = FLAGS_server_function_tolerance;
  options->server.include_linear_term = FLAGS_marginal_linear_term;
  options->server.sparse_linear_term = FLAGS_sparse_linear_term;
  options->simulation.step_period_s = FLAGS_step_period_s;
  options->simulation.comm_lag_s = FLAGS_comm_lag_s;
  options->threaded = FLAGS_runtime == "threaded";
  options->realtime_factor = FLAGS_realtime_factor;
}

Status LoadDatasetFromFlags(LoadedDataset* dataset) {
  const Status status =
      LoadDataset(FLAGS_dataset, FLAGS_poses_per_step, FLAGS_max_steps,
                  FLAGS_repair_information,
                  FLAGS_cache_dir.empty() ? DefaultCacheDir() : FLAGS_cache_dir, dataset);
  if (!status.ok() || FLAGS_ground_truth.empty()) return status;
  return LoadTruePoses(FLAGS_ground_truth, dataset);
}

}  // namespace csslam
