// csslam_run: one configuration on one dataset in the simulated runtime.

#include <cstdio>
#include <iostream>

#include <gflags/gflags.h>

#include "apps/experiment_flags.h"
#include "apps/experiment_io.h"
#include "apps/output_file.h"
#include "apps/progress.h"
#include "apps/tool.h"
#include "offload/experiment.h"

// The flags csslam_run shares with csslam_bench are in experiment_flags.cc.
DEFINE_string(config, "temporal",
              "fixed-lag, baseline, temporal or spatial (+s, +s:gp, +s:clt, +lc)");

namespace csslam {
namespace {

int Run() {
  ExperimentOptions options;
  FlagChecks checks;
  CheckExperimentFlags(&checks, &options);
  Configuration configuration;
  const Status config = ParseConfiguration(FLAGS_config, &configuration);
  checks.Require(config.ok(), "--config: " + config.message());
  if (!checks.ok()) return checks.Report();

  LoadedDataset dataset;
  std::cerr << "loading " << FLAGS_dataset << " and its pseudo ground truth...\n";
  Status status = LoadDatasetFromFlags(&dataset);
  if (!status.ok()) return Fail(status.message(), kExitFailure);
  RunMetrics metrics;
  SimulationResult result;
  Progress progress(FLAGS_config, static_cast<int>(dataset.steps.size()), FLAGS_progress, FLAGS_progress_period_s);
  status = RunExperiment(dataset.graph.pose_type(), dataset.steps, dataset.ground_truth,
                         configuration, options,
                         [&](int step, int) { progress.Update(step + 1); }, &metrics,
                         &result);
  progress.Finish();
  if (!status.ok()) return Fail(status.message(), kExitFailure);
  std::printf("%-16s transl %.4f m  rot %.5f rad  server %.4f s  floats %.0f  "
              "applied %d rejected %d\n",
              FLAGS_config.c_str(), metrics.translation_error_m.mean,
              metrics.rotation_error_rad.mean, metrics.server_time_s.mean,
              metrics.message_floats_mean, metrics.summaries_applied,
              metrics.summaries_rejected);
  if (!dataset.true_poses.empty()) {
    const TrueErrors truth = ComputeTrueErrors(dataset, metrics);
    std::printf("%-16s against the true poses: transl %.4f m  rot %.5f rad\n", "",
                truth.translation_m.mean, truth.rotation_rad.mean);
  }
  if (!FLAGS_trajectory_dir.empty()) {
    status = WriteTrajectories(FLAGS_trajectory_dir, FLAGS_config, dataset,
                               FLAGS_step_period_s, metrics, result.server_estimate);
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  }
  if (!FLAGS_output_json.empty()) {
    status = WriteJsonFile(FLAGS_output_json,
                           ExperimentJson(FLAGS_dataset, dataset, {{FLAGS_config, &metrics}}));
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  }
  return kExitSuccess;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  const int code = csslam::InitTool(
      "csslam_run",
      "replays a dataset through one client-server configuration (simulated runtime).\n"
      "  csslam_run [--dataset=FILE] [--config=temporal] [--output_json=FILE] "
      "[--trajectory_dir=DIR]",
      &argc, &argv);
  if (code >= 0) return code;
  return csslam::Run();
}
