csslam_library(estimator
  SOURCES graph_problem.cc initial_values.cc batch_solver.cc pseudo_ground_truth.cc
    marginalization.cc sparsification.cc
  PUBLIC_DEPS csslam::datasets csslam::factors Ceres::ceres Eigen3::Eigen glog::glog
  PRIVATE_DEPS CHOLMOD::CHOLMOD)
