# The bottom of the layers: what every library uses (Status, the result of an
# operation on untrusted input). Header-only.
add_library(csslam_base INTERFACE)
add_library(csslam::base ALIAS csslam_base)
set_target_properties(csslam_base PROPERTIES EXPORT_NAME base)
target_compile_features(csslam_base INTERFACE cxx_std_17)
target_include_directories(csslam_base INTERFACE
  $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>
  $<INSTALL_INTERFACE:include/csslam>)
install(FILES status.h DESTINATION include/csslam/base)
install(TARGETS csslam_base EXPORT csslamTargets)
