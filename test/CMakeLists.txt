add_library(csslam_test_main STATIC test_main.cc)
target_link_libraries(csslam_test_main PUBLIC GTest::gtest glog::glog)

# The tests of each library, in folders mirroring the library folders.
add_subdirectory(datasets)
add_subdirectory(factors)
add_subdirectory(estimator)
add_subdirectory(estimator/linear)
add_subdirectory(offload)
add_subdirectory(apps)

add_test(NAME install_consumer_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_consumer_test.sh ${PROJECT_BINARY_DIR}
          ${PROJECT_SOURCE_DIR})
add_test(NAME cli_contract_test
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/apps/cli_contract_test.sh ${PROJECT_BINARY_DIR}/apps
          ${PROJECT_SOURCE_DIR}/datasets/data)
# Every example command of the README, shortened (--max_steps).
add_test(NAME readme_examples_test
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/apps/readme_examples_test.py
          ${PROJECT_BINARY_DIR}/apps ${PROJECT_SOURCE_DIR})

# Network link (net/): codec unit tests and real processes on loopback.
add_subdirectory(${PROJECT_SOURCE_DIR}/net/test ${CMAKE_CURRENT_BINARY_DIR}/net)
