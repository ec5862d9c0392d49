# What every tool shares (apps/tool.h): the command line, exit codes, flag checks,
# the output helper and progress. nlohmann-json writes (and can read) the JSON.
find_package(nlohmann_json 3 REQUIRED)
add_library(csslam_tool STATIC tool.cc flag_checks.cc output_file.cc progress.cc)
target_link_libraries(csslam_tool PUBLIC csslam::datasets gflags glog::glog
  nlohmann_json::nlohmann_json)
target_compile_definitions(csslam_tool PRIVATE CSSLAM_VERSION="${PROJECT_VERSION}")
target_compile_options(csslam_tool PRIVATE -Wall -Wextra)
csslam_app(csslam_batch SOURCES csslam_batch.cc DEPS csslam::estimator)
csslam_app(csslam_generate SOURCES csslam_generate.cc DEPS csslam::datasets)
add_library(csslam_experiment_io STATIC experiment_io.cc)
target_link_libraries(csslam_experiment_io PUBLIC csslam::offload csslam_tool)
target_compile_options(csslam_experiment_io PRIVATE -Wall -Wextra)
# The flags of every tool that replays a dataset (csslam_run, csslam_bench,
# csslam_device), and those csslam_run and csslam_bench share beyond them.
add_library(csslam_stream_flags STATIC stream_flags.cc)
target_link_libraries(csslam_stream_flags PUBLIC csslam_experiment_io)
target_compile_definitions(csslam_stream_flags PRIVATE
  CSSLAM_DATA_DIR="${PROJECT_SOURCE_DIR}/datasets/data")
target_compile_options(csslam_stream_flags PRIVATE -Wall -Wextra)
add_library(csslam_experiment_flags STATIC experiment_flags.cc)
target_link_libraries(csslam_experiment_flags PUBLIC csslam_stream_flags)
target_compile_options(csslam_experiment_flags PRIVATE -Wall -Wextra)
csslam_app(csslam_run SOURCES csslam_run.cc DEPS csslam_experiment_flags)
csslam_app(csslam_bench SOURCES csslam_bench.cc map_bench.cc DEPS csslam_experiment_flags)
# The network roles (net/): the device tool links the device side only. The targets
# csslam_server/csslam_device are the offload libraries, so the tools' targets carry
# an _app suffix and keep their names as files.
csslam_app(csslam_server_app SOURCES csslam_server.cc DEPS csslam::net_server csslam::net_postgres)
csslam_app(csslam_device_app SOURCES csslam_device.cc
  DEPS csslam::net_device csslam_stream_flags)
set_target_properties(csslam_server_app PROPERTIES OUTPUT_NAME csslam_server)
set_target_properties(csslam_device_app PROPERTIES OUTPUT_NAME csslam_device)
# The health probe HAProxy's external-check runs against each server (deploy/haproxy.cfg).
add_executable(csslam_health csslam_health.cc)
target_link_libraries(csslam_health PRIVATE csslam::net_protocol csslam::net_admission)
target_compile_options(csslam_health PRIVATE -Wall -Wextra)
