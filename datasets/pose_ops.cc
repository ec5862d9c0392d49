#include "datasets/pose_ops.h"

#include <cmath>

#include <Eigen/Geometry>
#include <glog/logging.h>

#include "factors/pose_math.h"

namespace csslam {

Eigen::VectorXd IdentityPose(VariableType type) {
  Eigen::VectorXd identity = Eigen::VectorXd::Zero(AmbientSize(type));
  if (type == VariableType::kPose3) identity[6] = 1.0;
  return identity;
}

Eigen::VectorXd ComposePoses(VariableType type, const Eigen::VectorXd& a,
                             const Eigen::VectorXd& b) {
  CHECK_EQ(a.size(), AmbientSize(type));
  CHECK_EQ(b.size(), AmbientSize(type));
  if (type == VariableType::kPose2) return ComposePose2(a.data(), b.data());
  Eigen::VectorXd out = ComposePose3(a.data(), b.data());
  out.tail<4>().normalize();
  return out;
}

Eigen::VectorXd BetweenPoses(VariableType type, const Eigen::VectorXd& a,
                             const Eigen::VectorXd& b) {
  CHECK_EQ(a.size(), AmbientSize(type));
  CHECK_EQ(b.size(), AmbientSize(type));
  if (type == VariableType::kPose2) return BetweenPose2(a.data(), b.data());
  Eigen::VectorXd out = BetweenPose3(a.data(), b.data());
  out.tail<4>().normalize();
  return out;
}

Eigen::VectorXd InversePose(VariableType type, const Eigen::VectorXd& a) {
  return BetweenPoses(type, a, IdentityPose(type));
}

Eigen::VectorXd TransformPoint(const Eigen::VectorXd& pose, const Eigen::VectorXd& point) {
  CHECK_EQ(pose.size(), 7);
  CHECK_EQ(point.size(), 3);
  const Eigen::Quaterniond q(pose[6], pose[3], pose[4], pose[5]);
  return q.normalized() * point.head<3>() + pose.head<3>();
}

Eigen::VectorXd PointFromObservation(const Eigen::VectorXd& pose,
                                     const Eigen::VectorXd& sensor,
                                     const Eigen::VectorXd& z) {
  const Eigen::VectorXd in_body = sensor.size() == 0 ? z : TransformPoint(sensor, z);
  return TransformPoint(pose, in_body);
}

Eigen::VectorXd MoveRigidly(VariableType pose_type, VariableType type,
                            const Eigen::VectorXd& correction, const Eigen::VectorXd& value) {
  if (IsPose(type)) return ComposePoses(pose_type, correction, value);
  CHECK(pose_type == VariableType::kPose3) << "landmarks live in SE(3) graphs";
  return TransformPoint(correction, value);
}

Eigen::VectorXd Translation(VariableType type, const Eigen::VectorXd& pose) {
  return type == VariableType::kPose2 ? Eigen::VectorXd(pose.head<2>())
                                      : Eigen::VectorXd(pose.head<3>());
}

double RotationAngleBetween(VariableType type, const Eigen::VectorXd& a,
                            const Eigen::VectorXd& b) {
  if (type == VariableType::kPose2) return std::abs(WrapAngle(b[2] - a[2]));
  const Eigen::Quaterniond qa(a[6], a[3], a[4], a[5]);
  const Eigen::Quaterniond qb(b[6], b[3], b[4], b[5]);
  return qa.normalized().angularDistance(qb.normalized());
}

}  // namespace csslam
