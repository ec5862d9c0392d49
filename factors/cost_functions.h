#ifndef CSSLAM_FACTORS_COST_FUNCTIONS_H_
#define CSSLAM_FACTORS_COST_FUNCTIONS_H_

#include <ceres/cost_function.h>
#include <Eigen/Core>

#include "factors/variable_type.h"

namespace csslam {

// A relative-pose cost between two poses of `type` (RelativePose2Error or
// RelativePose3Error). The caller (or a ceres::Problem) takes ownership.
ceres::CostFunction* MakeRelativePoseCost(VariableType type,
                                          const Eigen::VectorXd& measurement,
                                          const Eigen::MatrixXd& information);
// A landmark observation from an SE(3) pose (factors/point_observation_error.h):
// `sensor` is the sensor's pose in the body frame [x y z qx qy qz qw] (empty:
// identity). Parameters (pose, point).
ceres::CostFunction* MakePointObservationCost(const Eigen::VectorXd& measurement,
                                              const Eigen::MatrixXd& information,
                                              const Eigen::VectorXd& sensor);
// A pinhole pixel observation (factors/pixel_projection_error.h), intrinsics
// [fx, fy, cx, cy]. Parameters (pose, point).
ceres::CostFunction* MakePixelProjectionCost(const Eigen::VectorXd& measurement,
                                             const Eigen::MatrixXd& information,
                                             const Eigen::VectorXd& sensor,
                                             const Eigen::VectorXd& intrinsics);
// A prior U (x ⊟ prior) on one pose of `type`, Ω on the tangent space.
ceres::CostFunction* MakePosePriorCost(VariableType type, const Eigen::VectorXd& prior,
                                       const Eigen::MatrixXd& information);

}  // namespace csslam

#endif  // CSSLAM_FACTORS_COST_FUNCTIONS_H_
