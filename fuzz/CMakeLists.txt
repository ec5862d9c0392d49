# Fuzz targets (README, "Fuzzing"). With CSSLAM_FUZZ (clang, scripts/fuzz.sh): the
# libFuzzer binaries. Otherwise: each target's replay of its checked-in corpus and of
# the crash inputs kept under regressions/, as a ctest case, and make_seed_corpus.
add_library(csslam_fuzz_world STATIC fuzz_world.cc)
target_compile_options(csslam_fuzz_world PRIVATE -Wall -Wextra)
target_link_libraries(csslam_fuzz_world
  PUBLIC csslam::offload csslam::net_protocol)

set(fuzz_targets g2o_reader_fuzzer step_fuzzer server_to_device_fuzzer)
set(g2o_reader_fuzzer_deps csslam::datasets)
set(step_fuzzer_deps csslam_fuzz_world)
set(server_to_device_fuzzer_deps csslam_fuzz_world)
foreach(target ${fuzz_targets})
  if(CSSLAM_FUZZ)
    add_executable(${target} ${target}.cc)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
    set(executable ${target})
  else()
    set(executable ${target}_replay)
    add_executable(${executable} ${target}.cc replay_main.cc)
    if(BUILD_TESTING)
      add_test(NAME fuzz_replay_${target}
        COMMAND ${executable} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${target}
                ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${target})
    endif()
  endif()
  target_compile_options(${executable} PRIVATE -Wall -Wextra)
  target_link_libraries(${executable} PRIVATE ${${target}_deps} glog::glog)
endforeach()

if(NOT CSSLAM_FUZZ)
  add_executable(make_seed_corpus make_seed_corpus.cc)
  target_compile_options(make_seed_corpus PRIVATE -Wall -Wextra)
  target_link_libraries(make_seed_corpus PRIVATE csslam_fuzz_world glog::glog)
endif()
