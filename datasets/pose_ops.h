#ifndef CSSLAM_DATASETS_POSE_OPS_H_
#define CSSLAM_DATASETS_POSE_OPS_H_

#include <Eigen/Core>

#include "datasets/pose_graph.h"

namespace csslam {

// Type-dispatched pose algebra on ambient vectors (see factors/pose_math.h).
Eigen::VectorXd IdentityPose(VariableType type);
// a ⊕ b.
Eigen::VectorXd ComposePoses(VariableType type, const Eigen::VectorXd& a,
                             const Eigen::VectorXd& b);
// a⁻¹ ⊕ b: the pose of b in a's frame.
Eigen::VectorXd BetweenPoses(VariableType type, const Eigen::VectorXd& a,
                             const Eigen::VectorXd& b);
// a⁻¹.
Eigen::VectorXd InversePose(VariableType type, const Eigen::VectorXd& a);

// Translation part (2 or 3 entries) and rotation angle between two poses' rotations.
Eigen::VectorXd Translation(VariableType type, const Eigen::VectorXd& pose);
double RotationAngleBetween(VariableType type, const Eigen::VectorXd& a,
                            const Eigen::VectorXd& b);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_POSE_OPS_H_
