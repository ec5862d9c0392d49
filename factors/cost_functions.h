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
// A prior U (x ⊟ prior) on one pose of `type`, Ω on the tangent space.
ceres::CostFunction* MakePosePriorCost(VariableType type, const Eigen::VectorXd& prior,
                                       const Eigen::MatrixXd& information);

}  // namespace csslam

#endif  // CSSLAM_FACTORS_COST_FUNCTIONS_H_
