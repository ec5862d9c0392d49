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

// The SE(3) pose `pose` applied to a point: R p + t.
Eigen::VectorXd TransformPoint(const Eigen::VectorXd& pose, const Eigen::VectorXd& point);
// The world point that a 3D observation z (in the sensor frame; sensor at `sensor` in
// the body frame, empty = identity) of pose `pose` stands for: pose ⊕ sensor ⊕ z.
Eigen::VectorXd PointFromObservation(const Eigen::VectorXd& pose,
                                     const Eigen::VectorXd& sensor,
                                     const Eigen::VectorXd& z);
// A variable moved rigidly by the SE(3)/SE(2) transform `correction` of pose type
// `pose_type`: poses are composed on the left, landmarks transformed.
Eigen::VectorXd MoveRigidly(VariableType pose_type, VariableType type,
                            const Eigen::VectorXd& correction, const Eigen::VectorXd& value);

// Translation part (2 or 3 entries; a landmark's position) and rotation angle between
// two poses' rotations.
Eigen::VectorXd Translation(VariableType type, const Eigen::VectorXd& pose);
double RotationAngleBetween(VariableType type, const Eigen::VectorXd& a,
                            const Eigen::VectorXd& b);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_POSE_OPS_H_
