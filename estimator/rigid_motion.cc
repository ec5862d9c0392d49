#include "estimator/rigid_motion.h"

#include <Eigen/Geometry>
#include <glog/logging.h>

#include "datasets/pose_ops.h"

namespace csslam {

namespace {

Eigen::Matrix3d Rotation3(VariableType pose_type, const Eigen::VectorXd& correction) {
  CHECK_EQ(correction.size(), AmbientSize(pose_type));
  if (pose_type == VariableType::kPose2) {
    Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
    rotation.topLeftCorner<2, 2>() = Eigen::Rotation2Dd(correction[2]).toRotationMatrix();
    return rotation;
  }
  CHECK(pose_type == VariableType::kPose3);
  return Eigen::Quaterniond(correction[6], correction[3], correction[4], correction[5])
      .normalized()
      .toRotationMatrix();
}

}  // namespace

Eigen::MatrixXd RigidMotionTangentMap(VariableType pose_type, VariableType type,
                                      const Eigen::VectorXd& correction) {
  const Eigen::Matrix3d rotation = Rotation3(pose_type, correction);
  Eigen::MatrixXd map = Eigen::MatrixXd::Identity(TangentSize(type), TangentSize(type));
  switch (type) {
    case VariableType::kPose2:
      // [R 0; 0 1]: the 2D rotation in the top-left of `rotation`, the angle unchanged.
      map.topLeftCorner<2, 2>() = rotation.topLeftCorner<2, 2>();
      break;
    case VariableType::kPose3:
      map.topLeftCorner<3, 3>() = rotation;
      map.bottomRightCorner<3, 3>() = rotation;
      break;
    case VariableType::kPoint3:
      CHECK(pose_type == VariableType::kPose3) << "landmarks live in SE(3) graphs";
      map = rotation;
      break;
  }
  return map;
}

LinearizedMarginal MoveMarginalRigidly(VariableType pose_type,
                                       const Eigen::VectorXd& correction,
                                       const LinearizedMarginal& marginal) {
  LinearizedMarginal moved = marginal;
  const int n = marginal.TangentDimension();
  CHECK_EQ(marginal.information.rows(), n);
  Eigen::MatrixXd map = Eigen::MatrixXd::Zero(n, n);
  int ambient = 0;
  int tangent = 0;
  for (size_t i = 0; i < marginal.keys.size(); ++i) {
    const VariableType type = marginal.types[i];
    const int a = AmbientSize(type);
    const int t = TangentSize(type);
    moved.linearization_point.segment(ambient, a) =
        MoveRigidly(pose_type, type, correction, marginal.linearization_point.segment(ambient, a));
    map.block(tangent, tangent, t, t) = RigidMotionTangentMap(pose_type, type, correction);
    ambient += a;
    tangent += t;
  }
  CHECK_EQ(tangent, n);
  CHECK_EQ(ambient, marginal.linearization_point.size());
  moved.information = map * marginal.information * map.transpose();
  moved.information = 0.5 * (moved.information + moved.information.transpose()).eval();
  moved.gradient = map * marginal.gradient;
  return moved;
}

}  // namespace csslam
