#include "apps/experiment_flags.h"

DEFINE_double(comm_lag_s, 0.01, "link lag each way (s)");
DEFINE_string(server_time, "measured",
              "server time per cycle: measured, fixed:SECONDS (the back end; packages "
              "then take no time), or trace:FILE (the cycle and package times a "
              "csslam_device run recorded in its DEVICE_ID_server_times.csv)");
DEFINE_bool(device_condense_core, true,
            "ablation: false solves the device's whole window every step instead of "
            "the live part with the summary's core frozen and condensed");
DEFINE_double(device_prior_floor, csslam::DeviceOptions().summary_prior_floor,
              "floor of a summary prior's eigenvalues, scaled to a unit diagonal, on "
              "the directions with information (0: as sent)");
DEFINE_string(device_prior_floor_scope, "auto",
              "where that floor applies: informed (the directions with information), "
              "all (the null directions too, and the core's condensed prior), or auto "
              "(all on SE(3) devices, informed on SE(2) ones)");
DEFINE_string(device_inline_relinearization, "auto",
              "when a loop closure moves the device's core within a step: resolve (the "
              "core relinearized and the step solved again), stop (the first solve "
              "stopped there first), recenter (the core only recentered inside the "
              "solve, relinearized after the answer), or auto (stop on SE(2) devices, "
              "recenter on SE(3) ones)");
DEFINE_bool(marginal_linear_term, true,
            "ablation: false drops the marginal's linear term g from summaries");
DEFINE_bool(sparse_linear_term, true,
            "ablation: false centres sparsified pieces at the server's estimate");
DEFINE_string(runtime, "simulated",
              "simulated (virtual clock, deterministic) or threaded (two threads, real "
              "clock, measured server time)");
DEFINE_string(output_json, "", "write the metrics here (JSON contract)");
DEFINE_string(trajectory_dir, "",
              "write per-step CSV and TUM trajectories (device, ground truth, server) here");
DEFINE_string(ground_truth, "",
              "g2o file of the true poses (csslam_generate --ground_truth_output): also "
              "score each step's answer against them (JSON, CSV, table)");

namespace csslam {

void CheckExperimentFlags(FlagChecks* checks, ExperimentOptions* options) {
  CheckStreamFlags(checks);
  checks->InputFile("ground_truth", FLAGS_ground_truth)
      .Real("comm_lag_s", FLAGS_comm_lag_s, 0.0, 3600.0)
      .Real("device_prior_floor", FLAGS_device_prior_floor, 0.0, 1.0)
      .OneOf("device_prior_floor_scope", FLAGS_device_prior_floor_scope,
             {"auto", "informed", "all"})
      .OneOf("device_inline_relinearization", FLAGS_device_inline_relinearization,
             {"auto", "resolve", "stop", "recenter"})
      .OneOf("runtime", FLAGS_runtime, {"simulated", "threaded"})
      .OutputFile("output_json", FLAGS_output_json)
      .OutputDir("trajectory_dir", FLAGS_trajectory_dir);
  const Status server_time = ParseServerTime(FLAGS_server_time, &options->simulation);
  checks->Require(server_time.ok(), server_time.message());
  options->separator_size = FLAGS_separator_size;
  options->device.iterations_per_step = FLAGS_device_iterations;
  options->device.condense_core = FLAGS_device_condense_core;
  options->device.summary_prior_floor = FLAGS_device_prior_floor;
  if (FLAGS_device_prior_floor_scope == "informed") {
    options->device.summary_prior_floor_scope = FloorScope::kInformedDirections;
  } else if (FLAGS_device_prior_floor_scope == "all") {
    options->device.summary_prior_floor_scope = FloorScope::kAllDirections;
  }
  if (FLAGS_device_inline_relinearization == "resolve") {
    options->device.inline_relinearization = InlineRelinearization::kResolve;
  } else if (FLAGS_device_inline_relinearization == "stop") {
    options->device.inline_relinearization = InlineRelinearization::kStopAndResolve;
  } else if (FLAGS_device_inline_relinearization == "recenter") {
    options->device.inline_relinearization = InlineRelinearization::kRecenter;
  }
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
  const Status status = LoadStreamFromFlags(dataset);
  if (!status.ok() || FLAGS_ground_truth.empty()) return status;
  return LoadTruePoses(FLAGS_ground_truth, dataset);
}

}  // namespace csslam
