# Added from test/CMakeLists.txt, after enable_testing().
csslam_test(net_codec_test DEPS csslam::net_protocol)
csslam_test(step_validator_test DEPS csslam::net_protocol csslam::device)
csslam_test(net_service_test DEPS csslam::net_server)
csslam_test(map_service_test DEPS csslam::net_server)
csslam_test(durability_test DEPS csslam::net_server csslam::device)
csslam_test(session_outage_test DEPS csslam::net_server csslam::device)
csslam_test(net_admission_test DEPS csslam::net_server csslam::net_device)
csslam_test(device_link_hello_test DEPS csslam::net_device)
# Real processes on loopback; each case bounded by its own timeout.
foreach(case m3500 shared_map shared_map_refused shared_map_restart four_devices server_restart server_paused link_delay two_servers
        refused_token tls exclusive log_unavailable big_hello stall idle idle_return log_cut
        haproxy haproxy_tokens)
  add_test(NAME net_process_${case}
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/net_process_test.sh ${PROJECT_BINARY_DIR}/apps
            ${PROJECT_SOURCE_DIR}/datasets/data ${case})
  # Real clocks: run alone so that a loaded machine slows but never starves them.
  set_tests_properties(net_process_${case} PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE
    LABELS network ENVIRONMENT "STRANGER=$<TARGET_FILE:hello_less_streams>")
endforeach()
# The server killed (SIGKILL) three times under four devices, restored from its
# write-ahead log each time: no acknowledged step lost (scripts/crash_test.sh).
add_test(NAME net_crash_recovery
  COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/crash_test.sh 3 1 ${PROJECT_BINARY_DIR}/crash_test)
set_tests_properties(net_crash_recovery PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE LABELS network
  ENVIRONMENT "APPS=${PROJECT_BINARY_DIR}/apps")
# The stranger of net_process_stall: streams that never say Hello.
add_executable(hello_less_streams hello_less_streams.cc)
target_link_libraries(hello_less_streams PRIVATE csslam::net_protocol)
# The PostgreSQL session logs, against a temporary cluster of the test's own
# (with_postgres.sh: fails, never skips, without the PostgreSQL binaries).
add_executable(postgres_step_log_test postgres_step_log_test.cc)
target_compile_options(postgres_step_log_test PRIVATE -Wall -Wextra)
target_link_libraries(postgres_step_log_test PRIVATE csslam::net_postgres csslam::device
  csslam_test_main GTest::gtest GTest::gmock)
add_test(NAME postgres_step_log_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/with_postgres.sh $<TARGET_FILE:postgres_step_log_test>)
set_tests_properties(postgres_step_log_test PROPERTIES TIMEOUT 300)
# The fleet (issue 26): PostgreSQL, HAProxy with TLS, three servers, four devices; one
# server killed, another drained: no acknowledged step lost, and each device's accuracy
# after the kill within 10% of an undisturbed run's beside it (scripts/fleet_test.sh).
add_test(NAME fleet_failover
  COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/fleet_test.sh ${PROJECT_BINARY_DIR}/fleet_test)
set_tests_properties(fleet_failover PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE LABELS network
  ENVIRONMENT "APPS=${PROJECT_BINARY_DIR}/apps")
# README's "Deploying a fleet" block as typed, as root (scripts/readme_fleet_test.sh): its
# fixed ports and /var/tmp/csslam-db, so alone.
add_test(NAME readme_fleet
  COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/readme_fleet_test.sh ${PROJECT_BINARY_DIR}/readme_fleet)
set_tests_properties(readme_fleet PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE LABELS network
  ENVIRONMENT "BUILD=${PROJECT_BINARY_DIR}")
# The session logs survive the database host: a synchronous standby promoted after the
# primary is killed mid-run; the server's session log reconnects (scripts/standby_test.sh).
add_test(NAME fleet_standby
  COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/standby_test.sh ${PROJECT_BINARY_DIR}/standby_test)
set_tests_properties(fleet_standby PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE LABELS network
  ENVIRONMENT "APPS=${PROJECT_BINARY_DIR}/apps")
