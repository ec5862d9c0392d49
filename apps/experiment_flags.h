#ifndef CSSLAM_APPS_EXPERIMENT_FLAGS_H_
#define CSSLAM_APPS_EXPERIMENT_FLAGS_H_

#include <gflags/gflags.h>

#include "apps/experiment_io.h"
#include "apps/flag_checks.h"
#include "offload/experiment.h"

// The flags csslam_run and csslam_bench share (defined once, in experiment_flags.cc),
// so that both take the same settings with the same meaning and checks.
DECLARE_string(dataset);
DECLARE_int32(separator_size);
DECLARE_int32(poses_per_step);
DECLARE_double(step_period_s);
DECLARE_double(comm_lag_s);
DECLARE_string(server_time);
DECLARE_int32(max_steps);
DECLARE_string(output_json);
DECLARE_string(trajectory_dir);
DECLARE_bool(progress);
DECLARE_double(progress_period_s);
DECLARE_string(ground_truth);

namespace csslam {

// Checks every shared flag (ranges, choices, the dataset readable, the output paths
// writable) and fills `options` from them (--server_time parsed).
void CheckExperimentFlags(FlagChecks* checks, ExperimentOptions* options);

// Loads --dataset with --poses_per_step, --max_steps, --repair_information and the
// pseudo-ground-truth cache of --cache_dir, and the true poses of --ground_truth.
Status LoadDatasetFromFlags(LoadedDataset* dataset);

}  // namespace csslam

#endif  // CSSLAM_APPS_EXPERIMENT_FLAGS_H_
