cmake_minimum_required(VERSION 3.16)
project(csslam VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(BUILD_TESTING "Build the GoogleTest suite" ON)
option(CSSLAM_BUILD_BENCHMARKS "Build the Google Benchmark targets" ON)
# libFuzzer targets under fuzz/ (clang only; scripts/fuzz.sh configures and runs them).
option(CSSLAM_FUZZ "Build the libFuzzer targets (clang, ASan + UBSan)" OFF)
if(CSSLAM_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "CSSLAM_FUZZ needs clang (CXX=clang++)")
  endif()
  # Every library is instrumented for coverage and checked by ASan and UBSan.
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined
    -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

# Eigen's dense kernels (the condensed priors and marginals, their factorizations)
# vectorized for the building machine's CPU (AVX2 with FMA here) instead of x86-64's
# baseline SSE2: the dense LLTs run about 2x faster and the device's dense-row p99
# drops 10-15% (bench/RESULTS.md, "eighth round"). Off by default: the binaries then
# need a CPU like the one that built them, and results are reproducible only to the
# last bits (with Eigen's storage aligned to 16 bytes for Ceres' sake, its AVX loops
# split by the data's address, so two runs in one process can round differently).
option(CSSLAM_NATIVE_ARCH "Compile for the building machine's CPU (-march=native)" OFF)
if(CSSLAM_NATIVE_ARCH)
  include(CheckCXXCompilerFlag)
  check_cxx_compiler_flag(-march=native CSSLAM_COMPILER_HAS_MARCH_NATIVE)
  if(CSSLAM_COMPILER_HAS_MARCH_NATIVE)
    add_compile_options(-march=native)
  endif()
  # Without AVX-512 on x86: it measured no faster than AVX2 on these LLTs, and GCC 12
  # reports false positives (-Warray-bounds, -Wmaybe-uninitialized) in Eigen's
  # AVX-512 kernels.
  check_cxx_compiler_flag(-mno-avx512f CSSLAM_COMPILER_HAS_MNO_AVX512F)
  if(CSSLAM_COMPILER_HAS_MARCH_NATIVE AND CSSLAM_COMPILER_HAS_MNO_AVX512F)
    add_compile_options(-mno-avx512f)
  endif()
  # GCC 12+ flags Eigen's never-taken packet paths for 3-vectors as reads past the end
  # once AVX is on (GCC bug 106247, Eigen issue 2506): a false positive, silenced.
  if(CSSLAM_COMPILER_HAS_MARCH_NATIVE AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    add_compile_options(-Wno-array-bounds)
  endif()
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres 2.1 REQUIRED)
find_package(glog REQUIRED)
find_package(gflags REQUIRED)
find_package(CHOLMOD REQUIRED)
# Dense Cholesky factors and symmetric eigen-decompositions by LAPACK (dpotrf, dsyevd:
# estimator/linear/dense_cholesky.h, symmetric_eigen.h): fast with the OpenBLAS that
# scripts/setup.sh installs; with a reference LAPACK, Eigen's are faster.
option(CSSLAM_LAPACK "Dense Cholesky and eigen-decompositions by LAPACK instead of Eigen" ON)
if(CSSLAM_LAPACK)
  include(CsslamLapack)
  csslam_find_lapack()
endif()

include(CsslamHelpers)

# Folders in dependency order: apps -> offload -> estimator -> datasets -> factors -> base.
add_subdirectory(base)
add_subdirectory(factors)
add_subdirectory(datasets)
add_subdirectory(estimator)
add_subdirectory(offload)
add_subdirectory(net)
add_subdirectory(apps)

if(BUILD_TESTING)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(test)
endif()
# After enable_testing(): the replay of the fuzz corpora is a ctest case.
add_subdirectory(fuzz)
if(CSSLAM_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()

# find_package(csslam) after cmake --install.
include(CMakePackageConfigHelpers)
install(EXPORT csslamTargets NAMESPACE csslam:: DESTINATION lib/cmake/csslam)
configure_package_config_file(cmake/csslamConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/csslamConfig.cmake INSTALL_DESTINATION lib/cmake/csslam)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/csslamConfigVersion.cmake
  COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/csslamConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/csslamConfigVersion.cmake
  cmake/FindCHOLMOD.cmake cmake/CsslamLapack.cmake DESTINATION lib/cmake/csslam)
