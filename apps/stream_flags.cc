#include "apps/stream_flags.h"

DEFINE_string(dataset, CSSLAM_DATA_DIR "/manhattan.g2o", "g2o pose graph to replay");
DEFINE_int32(separator_size, 300, "W: separators per summary and the device window");
DEFINE_int32(poses_per_step, 10, "poses arriving per step");
DEFINE_double(step_period_s, 0.02, "time between steps (s)");
DEFINE_double(realtime_factor, 1.0,
              "replay this many times faster than real time (csslam_run, csslam_bench: "
              "the threaded runtime)");
DEFINE_int32(max_steps, 0, "replay only this many steps (0: all)");
DEFINE_int32(device_iterations, 10, "device Levenberg-Marquardt iterations per step");
DEFINE_int32(server_iterations, 20, "server Levenberg-Marquardt iterations per cycle");
DEFINE_double(server_function_tolerance, 1e-10,
              "server solver's relative cost-change tolerance per cycle");
DEFINE_string(cache_dir, "", "pseudo-ground-truth cache (default ~/.cache/csslam)");
DEFINE_bool(repair_information, false,
            "repair non-positive-definite information matrices instead of refusing");
DEFINE_bool(progress, true, "show progress on stderr");
DEFINE_double(progress_period_s, 5.0,
              "when stderr is not a terminal: seconds between progress lines (0: a line "
              "every step)");

namespace csslam {

void CheckStreamFlags(FlagChecks* checks) {
  checks->InputFile("dataset", FLAGS_dataset)
      .Int("separator_size", FLAGS_separator_size, 1, 100000)
      .Int("poses_per_step", FLAGS_poses_per_step, 1, 1000000)
      .Real("step_period_s", FLAGS_step_period_s, 0.0, 3600.0, /*above_min=*/true)
      .Real("realtime_factor", FLAGS_realtime_factor, 0.0, 1e6, /*above_min=*/true)
      .Int("max_steps", FLAGS_max_steps, 0, 100000000)
      .Int("device_iterations", FLAGS_device_iterations, 1, 10000)
      .Int("server_iterations", FLAGS_server_iterations, 1, 10000)
      .Real("server_function_tolerance", FLAGS_server_function_tolerance, 0.0, 1.0)
      .Real("progress_period_s", FLAGS_progress_period_s, 0.0, 1e6);
}

Status LoadStreamFromFlags(LoadedDataset* dataset) {
  return LoadDataset(FLAGS_dataset, FLAGS_poses_per_step, FLAGS_max_steps,
                     FLAGS_repair_information,
                     FLAGS_cache_dir.empty() ? DefaultCacheDir() : FLAGS_cache_dir, dataset);
}

}  // namespace csslam
