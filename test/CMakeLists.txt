add_library(csslam_test_main STATIC test_main.cc)
target_link_libraries(csslam_test_main PUBLIC GTest::gtest glog::glog)

csslam_test(pose_ops_test DEPS csslam::datasets)
csslam_test(g2o_io_test DEPS csslam::datasets)
csslam_test(initial_guess_test DEPS csslam::datasets)
csslam_test(synthetic_test DEPS csslam::datasets)
csslam_test(step_stream_test DEPS csslam::estimator)
csslam_test(tool_test DEPS csslam_tool)
csslam_test(factors_test DEPS csslam::factors csslam::datasets)
csslam_test(linear_prior_cost_test DEPS csslam::factors csslam::datasets)
csslam_test(graph_problem_test DEPS csslam::estimator)
csslam_test(batch_solver_test DEPS csslam::estimator)
csslam_test(kept_system_solver_test DEPS csslam::estimator)
csslam_test(pseudo_ground_truth_test DEPS csslam::estimator)
csslam_test(marginalization_test DEPS csslam::estimator)
csslam_test(client_server_test DEPS csslam::offload)
csslam_test(device_test DEPS csslam::device csslam::server)
csslam_test(m3500_exactness_test DEPS csslam::offload)
csslam_test(sparsified_conditioning_test DEPS csslam::offload)
csslam_test(server_cycle_test DEPS csslam::offload)
csslam_test(server_exactness_test DEPS csslam::offload)
csslam_test(threaded_runtime_test DEPS csslam::offload)
csslam_test(sparsification_test DEPS csslam::estimator)
csslam_test(landmark_test DEPS csslam::estimator)
csslam_test(landmark_client_server_test DEPS csslam::offload)
add_test(NAME install_consumer_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer_test.sh ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
add_test(NAME cli_contract_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_contract_test.sh ${PROJECT_BINARY_DIR}/apps
          ${PROJECT_SOURCE_DIR}/datasets/data)
# Every example command of the README, shortened (--max_steps).
add_test(NAME readme_examples_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/readme_examples_test.py
          ${PROJECT_BINARY_DIR}/apps ${PROJECT_SOURCE_DIR})

# Network link (net/): codec unit tests and real processes on loopback.
add_subdirectory(${PROJECT_SOURCE_DIR}/net/test ${CMAKE_CURRENT_BINARY_DIR}/net)
csslam_test(vio_generator_test DEPS csslam::estimator)
csslam_test(server_concurrency_test DEPS csslam::device csslam::server)
csslam_test(server_time_trace_test DEPS csslam::offload)
csslam_test(core_condensation_test DEPS csslam::estimator)
csslam_test(window_solver_test DEPS csslam::estimator)
csslam_test(dense_cholesky_test DEPS csslam::estimator)
csslam_test(sparse_cholesky_test DEPS csslam::estimator)
csslam_test(block_cholesky_test DEPS csslam::estimator)
csslam_test(symmetric_eigen_test DEPS csslam::estimator)
csslam_test(device_solver_test DEPS csslam::device)
csslam_test(device_step_test DEPS csslam::device csslam::server)
csslam_test(device_oracle_test DEPS csslam::offload)
csslam_test(separators_test DEPS csslam::offload)
