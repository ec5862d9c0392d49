#include "factors/cost_functions.h"

#include <glog/logging.h>

#include "factors/pose_prior_error.h"
#include "factors/relative_pose_error.h"

namespace csslam {

ceres::CostFunction* MakeRelativePoseCost(VariableType type,
                                          const Eigen::VectorXd& measurement,
                                          const Eigen::MatrixXd& information) {
  switch (type) {
    case VariableType::kPose2:
      return RelativePose2Error::Create(measurement, information);
    case VariableType::kPose3:
      return RelativePose3Error::Create(measurement, information);
  }
  LOG(FATAL) << "unknown variable type";
  return nullptr;
}

ceres::CostFunction* MakePosePriorCost(VariableType type, const Eigen::VectorXd& prior,
                                       const Eigen::MatrixXd& information) {
  switch (type) {
    case VariableType::kPose2:
      return Pose2PriorError::Create(prior, information);
    case VariableType::kPose3:
      return Pose3PriorError::Create(prior, information);
  }
  LOG(FATAL) << "unknown variable type";
  return nullptr;
}

}  // namespace csslam
