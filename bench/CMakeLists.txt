# Google Benchmark targets (CSSLAM_BUILD_BENCHMARKS). Results: bench/RESULTS.md.
add_library(csslam_benchmark_main STATIC benchmark_main.cc)
target_link_libraries(csslam_benchmark_main PUBLIC benchmark::benchmark glog::glog)

# csslam_benchmark(NAME SOURCE DEPS...): a benchmark executable on the shared main.
function(csslam_benchmark name source)
  add_executable(${name} ${source})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  target_link_libraries(${name} PRIVATE ${ARGN} csslam_benchmark_main)
  target_compile_definitions(${name} PRIVATE
    CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")
endfunction()

csslam_benchmark(csslam_batch_benchmark batch_benchmark.cc csslam::estimator)
csslam_benchmark(csslam_core_benchmark core_benchmark.cc csslam::offload)
csslam_benchmark(csslam_perf_benchmark perf_benchmark.cc csslam::offload)
# The session logs' throughput and commit latency, file vs PostgreSQL (RESULTS.md,
# "Fleet (issue 26)"); not a Google Benchmark: N threads at once, latency percentiles.
add_executable(step_log_throughput step_log_throughput.cc)
target_compile_options(step_log_throughput PRIVATE -Wall -Wextra)
target_link_libraries(step_log_throughput PRIVATE csslam::net_postgres csslam::device gflags)
target_compile_definitions(step_log_throughput PRIVATE
  CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")
