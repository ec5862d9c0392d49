#ifndef CSSLAM_APPS_EXPERIMENT_FLAGS_H_
#define CSSLAM_APPS_EXPERIMENT_FLAGS_H_

#include <gflags/gflags.h>

#include "apps/experiment_io.h"
#include "apps/flag_checks.h"
#include "apps/stream_flags.h"
#include "offload/experiment.h"

// The flags csslam_run and csslam_bench share beyond the stream's (stream_flags.h),
// defined once in experiment_flags.cc, so that both take the same settings with the
// same meaning and checks.
DECLARE_double(comm_lag_s);
DECLARE_string(server_time);
DECLARE_string(output_json);
DECLARE_string(trajectory_dir);
DECLARE_string(ground_truth);

namespace csslam {

// Checks every shared flag, the stream's too (ranges, choices, the dataset readable,
// the output paths writable) and fills `options` from them (--server_time parsed).
void CheckExperimentFlags(FlagChecks* checks, ExperimentOptions* options);

// LoadStreamFromFlags, and the true poses of --ground_truth.
Status LoadDatasetFromFlags(LoadedDataset* dataset);

}  // namespace csslam

#endif  // CSSLAM_APPS_EXPERIMENT_FLAGS_H_
