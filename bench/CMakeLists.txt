# Google Benchmark targets (CSSLAM_BUILD_BENCHMARKS). Results: bench/RESULTS.md.
add_executable(csslam_batch_benchmark batch_benchmark.cc)
target_compile_options(csslam_batch_benchmark PRIVATE -Wall -Wextra)
target_link_libraries(csslam_batch_benchmark PRIVATE csslam::estimator benchmark::benchmark)
target_compile_definitions(csslam_batch_benchmark PRIVATE
  CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")

add_executable(csslam_core_benchmark core_benchmark.cc)
target_compile_options(csslam_core_benchmark PRIVATE -Wall -Wextra)
target_link_libraries(csslam_core_benchmark PRIVATE csslam::offload benchmark::benchmark)
target_compile_definitions(csslam_core_benchmark PRIVATE
  CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")
