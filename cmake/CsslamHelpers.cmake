# csslam_library(NAME SOURCES ... [PUBLIC_DEPS ...] [PRIVATE_DEPS ...])
# One library per folder, aliased csslam::NAME, headers installed under
# include/csslam/<folder>/ so that consumers include "folder/header.h" as in-tree code does.
function(csslam_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(csslam_${name} ${ARG_SOURCES})
  add_library(csslam::${name} ALIAS csslam_${name})
  set_target_properties(csslam_${name} PROPERTIES EXPORT_NAME ${name})
  target_compile_features(csslam_${name} PUBLIC cxx_std_17)
  # Eigen objects aligned as in an SSE2 build (Debian's Ceres), whatever vector units
  # CSSLAM_NATIVE_ARCH enables: a fixed-size Eigen member then has one layout in our
  # code, its consumers' and Ceres' (Eigen's documented way to mix AVX and SSE code).
  target_compile_definitions(csslam_${name} PUBLIC EIGEN_MAX_ALIGN_BYTES=16)
  target_compile_options(csslam_${name} PRIVATE -Wall -Wextra)
  target_include_directories(csslam_${name} PUBLIC
    $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
    $<INSTALL_INTERFACE:include/csslam>)
  target_link_libraries(csslam_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
  file(GLOB headers ${CMAKE_CURRENT_SOURCE_DIR}/*.h)
  get_filename_component(folder ${CMAKE_CURRENT_SOURCE_DIR} NAME)
  install(FILES ${headers} DESTINATION include/csslam/${folder})
  install(TARGETS csslam_${name} EXPORT csslamTargets
    ARCHIVE DESTINATION lib LIBRARY DESTINATION lib RUNTIME DESTINATION bin)
endfunction()

# csslam_app(NAME SOURCES ... DEPS ...): a gflags tool, installed to bin/.
function(csslam_app name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} csslam_tool gflags glog::glog)
  target_compile_definitions(${name} PRIVATE
    CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")
  install(TARGETS ${name} RUNTIME DESTINATION bin)
endfunction()

# csslam_test(NAME DEPS ...): test/NAME.cc linked with GoogleTest, registered with ctest.
function(csslam_test name)
  cmake_parse_arguments(ARG "" "" "DEPS;LABELS" ${ARGN})
  add_executable(${name} ${name}.cc)
  target_compile_options(${name} PRIVATE -Wall -Wextra)
  target_link_libraries(${name} PRIVATE ${ARG_DEPS} csslam_test_main GTest::gtest GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")
  add_test(NAME ${name} COMMAND ${name})
  if(ARG_LABELS)
    set_tests_properties(${name} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
endfunction()
