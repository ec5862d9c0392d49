#ifndef CSSLAM_ESTIMATOR_RIGID_MOTION_H_
#define CSSLAM_ESTIMATOR_RIGID_MOTION_H_

#include <Eigen/Core>

#include "estimator/linearized_marginal.h"

namespace csslam {

// A rigid motion A = (R, t) of the whole world, applied on the left (pose x ↦ A ⊕ x,
// landmark p ↦ R p + t; datasets/pose_ops.h MoveRigidly), seen in the tangent
// coordinates of factors/variable_type.h: A ⊕ (x ⊞ δ) = (A ⊕ x) ⊞ (M δ) exactly, with
// M = diag(R, 1) for SE(2) ([dt; dθ]), diag(R, R) for SE(3) ([dp; w], the rotation
// updated on the left) and R for a point. M is orthogonal and does not depend on x.
Eigen::MatrixXd RigidMotionTangentMap(VariableType pose_type, VariableType type,
                                      const Eigen::VectorXd& correction);

// The same Gaussian after the motion `correction` (a pose of type `pose_type`):
// x̄ ↦ A ⊕ x̄ per block, Λ ↦ M Λ Mᵀ, g ↦ M g, so that its cost at A ⊕ x equals the
// original's at x for every x (the relative-pose factors it summarizes do not see a
// motion of the whole world). How a shared map's server expresses a marginal formed
// in the map's frame in one device's frame.
LinearizedMarginal MoveMarginalRigidly(VariableType pose_type,
                                       const Eigen::VectorXd& correction,
                                       const LinearizedMarginal& marginal);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_RIGID_MOTION_H_
