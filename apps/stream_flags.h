#ifndef CSSLAM_APPS_STREAM_FLAGS_H_
#define CSSLAM_APPS_STREAM_FLAGS_H_

#include <gflags/gflags.h>

#include "apps/experiment_io.h"
#include "apps/flag_checks.h"

// The flags of every tool that replays a dataset as a stream of steps and solves it
// (csslam_run, csslam_bench, csslam_device), defined once in stream_flags.cc so that
// they mean, default and check the same everywhere.
DECLARE_string(dataset);
DECLARE_int32(separator_size);
DECLARE_int32(poses_per_step);
DECLARE_double(step_period_s);
DECLARE_double(realtime_factor);
DECLARE_int32(max_steps);
DECLARE_int32(device_iterations);
DECLARE_int32(server_iterations);
DECLARE_double(server_function_tolerance);
DECLARE_string(cache_dir);
DECLARE_bool(repair_information);
DECLARE_bool(progress);
DECLARE_double(progress_period_s);

namespace csslam {

// Checks the ranges of the flags above and that --dataset is readable.
void CheckStreamFlags(FlagChecks* checks);

// Loads --dataset as steps of --poses_per_step (at most --max_steps), repaired with
// --repair_information, with its pseudo ground truth from the cache of --cache_dir.
Status LoadStreamFromFlags(LoadedDataset* dataset);

}  // namespace csslam

#endif  // CSSLAM_APPS_STREAM_FLAGS_H_
