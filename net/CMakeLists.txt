# The device-server link over gRPC (README, "Network: csslam_server and csslam_device").
# Debian 12's grpc ships pkg-config files but no CMake package, so both come from
# pkg-config; protoc and grpc_cpp_plugin generate the code at build time.
find_package(PkgConfig REQUIRED)
pkg_check_modules(GRPCPP REQUIRED IMPORTED_TARGET grpc++)
pkg_check_modules(PROTOBUF REQUIRED IMPORTED_TARGET protobuf)
find_program(CSSLAM_PROTOC protoc REQUIRED)
find_program(CSSLAM_GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(proto_out ${CMAKE_CURRENT_BINARY_DIR}/proto)
file(MAKE_DIRECTORY ${proto_out})
set(proto_generated
  ${proto_out}/csslam.pb.cc ${proto_out}/csslam.pb.h
  ${proto_out}/csslam.grpc.pb.cc ${proto_out}/csslam.grpc.pb.h)
add_custom_command(
  OUTPUT ${proto_generated}
  COMMAND ${CSSLAM_PROTOC} --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/proto
          --cpp_out=${proto_out} --grpc_out=${proto_out}
          --plugin=protoc-gen-grpc=${CSSLAM_GRPC_CPP_PLUGIN}
          ${CMAKE_CURRENT_SOURCE_DIR}/proto/csslam.proto
  DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/proto/csslam.proto
  COMMENT "protoc: net/proto/csslam.proto")

# Internal to the two network tools: not part of the installed csslam package (its
# config would have to find grpc++ and protobuf for every consumer).
function(csslam_net_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(csslam_${name} STATIC ${ARG_SOURCES})
  add_library(csslam::${name} ALIAS csslam_${name})
  target_compile_features(csslam_${name} PUBLIC cxx_std_17)
  target_include_directories(csslam_${name} PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  target_link_libraries(csslam_${name} PUBLIC ${ARG_PUBLIC_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
endfunction()

csslam_net_library(net_protocol
  SOURCES ${proto_generated} codec.cc step_validator.cc
  PUBLIC_DEPS csslam::offload_common PkgConfig::GRPCPP PkgConfig::PROTOBUF glog::glog)
# Our own sources get the project's warnings; the generated ones are not ours to fix.
set_source_files_properties(codec.cc step_validator.cc PROPERTIES COMPILE_OPTIONS "-Wall;-Wextra")

# Admission: the tokens file, the token check, the loopback rule. SHA-256 and a
# constant-time compare from OpenSSL's libcrypto (libssl-dev).
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
csslam_net_library(net_admission
  SOURCES admission.cc host_port.cc
  PUBLIC_DEPS glog::glog
  PRIVATE_DEPS OpenSSL::Crypto)

# The device side links no server code (docs/concepts.md, "Layering").
csslam_net_library(net_device
  SOURCES device_link.cc
  PUBLIC_DEPS csslam::device csslam::net_protocol csslam::net_admission)
# zlib: the CRC-32 of the write-ahead log's records.
find_package(ZLIB REQUIRED)
csslam_net_library(net_server
  SOURCES directory_lock.cc durable_file.cc step_log.cc session_map.cc session.cc
    map_table.cc map_session.cc
    stream_gate.cc offload_service.cc offload_service_maps.cc
  PUBLIC_DEPS csslam::offload csslam::net_protocol csslam::net_admission ZLIB::ZLIB)
# Session logs in PostgreSQL (libpq, Debian's libpq-dev) for a fleet: linked by
# csslam_server only, never by the device side.
pkg_check_modules(LIBPQ REQUIRED IMPORTED_TARGET libpq)
csslam_net_library(net_postgres
  SOURCES postgres_step_log.cc
  PUBLIC_DEPS csslam::net_server PkgConfig::LIBPQ)
set_source_files_properties(admission.cc host_port.cc directory_lock.cc device_link.cc
  postgres_step_log.cc
  durable_file.cc step_log.cc stream_gate.cc
  session_map.cc session.cc
  offload_service.cc offload_service_maps.cc map_table.cc map_session.cc
  PROPERTIES COMPILE_OPTIONS "-Wall;-Wextra")

# Tests: net/test/CMakeLists.txt, added from test/CMakeLists.txt (after enable_testing).
