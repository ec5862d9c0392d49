#include "factors/cost_functions.h"

#include <glog/logging.h>

#include "factors/pixel_projection_error.h"
#include "factors/point_observation_error.h"
#include "factors/pose_prior_error.h"
#include "factors/relative_pose2_cost.h"
#include "factors/relative_pose3_cost.h"
#include "factors/relative_pose_error.h"

namespace csslam {

ceres::CostFunction* MakeRelativePoseCost(VariableType type,
                                          const Eigen::VectorXd& measurement,
                                          const Eigen::MatrixXd& information) {
  switch (type) {
    case VariableType::kPose2:
      return RelativePose2Cost::Create(measurement, information);
    case VariableType::kPose3:
      return RelativePose3Cost::Create(measurement, information);
    case VariableType::kPoint3:
      break;
  }
  LOG(FATAL) << "unknown variable type";
  return nullptr;
}

namespace {

Eigen::Matrix<double, 7, 1> SensorOrIdentity(const Eigen::VectorXd& sensor) {
  Eigen::Matrix<double, 7, 1> s;
  s << 0, 0, 0, 0, 0, 0, 1;
  if (sensor.size() == 0) return s;
  CHECK_EQ(sensor.size(), 7) << "sensor offset";
  return sensor;
}

}  // namespace

ceres::CostFunction* MakePointObservationCost(const Eigen::VectorXd& measurement,
                                              const Eigen::MatrixXd& information,
                                              const Eigen::VectorXd& sensor) {
  CHECK_EQ(measurement.size(), 3) << "point observation";
  return PointObservationError::Create(measurement, information, SensorOrIdentity(sensor));
}

ceres::CostFunction* MakePixelProjectionCost(const Eigen::VectorXd& measurement,
                                             const Eigen::MatrixXd& information,
                                             const Eigen::VectorXd& sensor,
                                             const Eigen::VectorXd& intrinsics) {
  CHECK_EQ(measurement.size(), 2) << "pixel observation";
  CHECK_EQ(intrinsics.size(), 4) << "pinhole intrinsics";
  return PixelProjectionError::Create(measurement, information, SensorOrIdentity(sensor),
                                      intrinsics);
}

ceres::CostFunction* MakePosePriorCost(VariableType type, const Eigen::VectorXd& prior,
                                       const Eigen::MatrixXd& information) {
  switch (type) {
    case VariableType::kPose2:
      return Pose2PriorError::Create(prior, information);
    case VariableType::kPose3:
      return Pose3PriorError::Create(prior, information);
    case VariableType::kPoint3:
      break;
  }
  LOG(FATAL) << "unknown variable type";
  return nullptr;
}

}  // namespace csslam
