#include <random>

#include <gtest/gtest.h>

#include "datasets/pose_ops.h"
#include "factors/pose_math.h"
#include "test/random_pose.h"

namespace csslam {
namespace {

// Homogeneous matrix of a pose: an independent route to composition.
Eigen::Matrix4d ToMatrix(VariableType type, const Eigen::VectorXd& p) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  if (type == VariableType::kPose2) {
    m.block<2, 2>(0, 0) = Eigen::Rotation2Dd(p[2]).toRotationMatrix();
    m.block<2, 1>(0, 3) = p.head<2>();
  } else {
    m.block<3, 3>(0, 0) = Eigen::Quaterniond(p[6], p[3], p[4], p[5]).toRotationMatrix();
    m.block<3, 1>(0, 3) = p.head<3>();
  }
  return m;
}

class PoseOpsTest : public ::testing::TestWithParam<VariableType> {};

TEST_P(PoseOpsTest, ComposeAndBetweenMatchHomogeneousMatrices) {
  const VariableType type = GetParam();
  std::mt19937 rng(1);
  for (int i = 0; i < 50; ++i) {
    const Eigen::VectorXd a = RandomPose(type, &rng), b = RandomPose(type, &rng);
    EXPECT_LT((ToMatrix(type, ComposePoses(type, a, b)) - ToMatrix(type, a) * ToMatrix(type, b))
                  .norm(),
              1e-12);
    EXPECT_LT((ToMatrix(type, BetweenPoses(type, a, b)) -
               ToMatrix(type, a).inverse() * ToMatrix(type, b))
                  .norm(),
              1e-12);
    EXPECT_LT(RotationAngleBetween(type, ComposePoses(type, a, InversePose(type, a)),
                                   IdentityPose(type)),
              1e-9);
  }
}

TEST(PoseMathTest, WrapAngleStaysInRange) {
  for (double a = -20.0; a < 20.0; a += 0.37) {
    const double w = WrapAngle(a);
    EXPECT_GE(w, -M_PI);
    EXPECT_LT(w, M_PI);
    EXPECT_NEAR(std::remainder(w - a, 2 * M_PI), 0.0, 1e-12);
  }
}

INSTANTIATE_TEST_SUITE_P(BothTypes, PoseOpsTest,
                         ::testing::Values(VariableType::kPose2, VariableType::kPose3),
                         [](const auto& info) {
                           return std::string(VariableTypeName(info.param));
                         });

}  // namespace
}  // namespace csslam
