# The device side never includes the server side: both share messages and channels.
csslam_library(offload_common
  SOURCES messages.cc separators.cc
  PUBLIC_DEPS csslam::estimator)
csslam_library(device
  SOURCES device.cc device_validation.cc device_step.cc
  PUBLIC_DEPS csslam::offload_common)
csslam_library(server
  SOURCES server.cc map_server.cc
  PUBLIC_DEPS csslam::offload_common)
csslam_library(offload
  SOURCES simulation.cc server_time_trace.cc threaded_runtime.cc metrics.cc configuration.cc
          experiment.cc map_simulation.cc map_experiment.cc
  PUBLIC_DEPS csslam::device csslam::server)
# The device's condensed per-step solve (the last summary's core frozen and condensed).
target_sources(csslam_device PRIVATE device_solver.cc)
# Cost of a configuration on a stream (csslam_bench --perf, bench/perf_benchmark.cc).
target_sources(csslam_offload PRIVATE perf_report.cc)
