csslam_app(csslam_batch SOURCES csslam_batch.cc DEPS csslam::estimator)
csslam_app(csslam_generate SOURCES csslam_generate.cc DEPS csslam::datasets)
add_library(csslam_experiment_io STATIC experiment_io.cc)
target_link_libraries(csslam_experiment_io PUBLIC csslam::offload gflags)
target_compile_options(csslam_experiment_io PRIVATE -Wall -Wextra)
csslam_app(csslam_run SOURCES csslam_run.cc DEPS csslam_experiment_io)
csslam_app(csslam_bench SOURCES csslam_bench.cc DEPS csslam_experiment_io)
# The network roles (net/): the device tool links the device side only. The targets
# csslam_server/csslam_device are the offload libraries, so the tools' targets carry
# an _app suffix and keep their names as files.
csslam_app(csslam_server_app SOURCES csslam_server.cc DEPS csslam::net_server)
csslam_app(csslam_device_app SOURCES csslam_device.cc
  DEPS csslam::net_device csslam_experiment_io)
set_target_properties(csslam_server_app PROPERTIES OUTPUT_NAME csslam_server)
set_target_properties(csslam_device_app PROPERTIES OUTPUT_NAME csslam_device)
