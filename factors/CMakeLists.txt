csslam_library(factors
  SOURCES variable_type.cc pose_manifolds.cc cost_functions.cc
          relative_pose2_cost.cc relative_pose3_cost.cc
  PUBLIC_DEPS csslam::base Eigen3::Eigen Ceres::ceres glog::glog)
