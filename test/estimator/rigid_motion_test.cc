#include "estimator/rigid_motion.h"

#include <random>

#include <gtest/gtest.h>

#include "datasets/pose_ops.h"
#include "factors/pose_manifolds.h"
#include "test/random_pose.h"

namespace csslam {
namespace {

Eigen::VectorXd Plus(VariableType type, const Eigen::VectorXd& x, const Eigen::VectorXd& d) {
  Eigen::VectorXd out(x.size());
  ManifoldPlus(type, x.data(), d.data(), out.data());
  return out;
}

Eigen::VectorXd Minus(VariableType type, const Eigen::VectorXd& y, const Eigen::VectorXd& x) {
  Eigen::VectorXd out(TangentSize(type));
  MinusWithJacobian(type, y.data(), x.data(), out.data(), nullptr);
  return out;
}

Eigen::VectorXd RandomValue(VariableType type, std::mt19937* rng) {
  if (IsPose(type)) return RandomPose(type, rng);
  std::uniform_real_distribution<double> u(-3.0, 3.0);
  return Eigen::Vector3d(u(*rng), u(*rng), u(*rng));
}

// ½ δᵀΛδ + gᵀδ at the values `x` (concatenated ambient), δ = x ⊟ x̄ per block.
double Cost(const LinearizedMarginal& marginal, const Eigen::VectorXd& x) {
  Eigen::VectorXd delta(marginal.TangentDimension());
  int a = 0, t = 0;
  for (const VariableType type : marginal.types) {
    delta.segment(t, TangentSize(type)) =
        Minus(type, x.segment(a, AmbientSize(type)),
              marginal.linearization_point.segment(a, AmbientSize(type)));
    a += AmbientSize(type);
    t += TangentSize(type);
  }
  return 0.5 * delta.dot(marginal.information * delta) + marginal.gradient.dot(delta);
}

void CheckMotion(VariableType pose_type, const std::vector<VariableType>& types, int seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 0.2);
  LinearizedMarginal marginal;
  marginal.types = types;
  int ambient = 0, tangent = 0;
  for (const VariableType type : types) {
    ambient += AmbientSize(type);
    tangent += TangentSize(type);
  }
  marginal.keys.resize(types.size());
  marginal.linearization_point.resize(ambient);
  for (int i = 0, a = 0; i < static_cast<int>(types.size()); a += AmbientSize(types[i]), ++i) {
    marginal.keys[i] = i;
    marginal.linearization_point.segment(a, AmbientSize(types[i])) = RandomValue(types[i], &rng);
  }
  const Eigen::MatrixXd root = Eigen::MatrixXd::NullaryExpr(tangent, tangent, [&] { return n(rng); });
  marginal.information = root.transpose() * root;
  marginal.gradient = Eigen::VectorXd::NullaryExpr(tangent, [&] { return n(rng); });
  const Eigen::VectorXd correction = RandomPose(pose_type, &rng);
  const LinearizedMarginal moved = MoveMarginalRigidly(pose_type, correction, marginal);
  EXPECT_EQ(moved.keys, marginal.keys);
  for (int trial = 0; trial < 5; ++trial) {
    Eigen::VectorXd x(ambient), x_moved(ambient);
    for (int i = 0, a = 0, t = 0; i < static_cast<int>(types.size()); ++i) {
      const VariableType type = types[i];
      const Eigen::VectorXd d = Eigen::VectorXd::NullaryExpr(TangentSize(type), [&] { return n(rng); });
      const Eigen::VectorXd bar = marginal.linearization_point.segment(a, AmbientSize(type));
      x.segment(a, AmbientSize(type)) = Plus(type, bar, d);
      x_moved.segment(a, AmbientSize(type)) =
          MoveRigidly(pose_type, type, correction, x.segment(a, AmbientSize(type)));
      // The tangent map: A ⊕ (x̄ ⊞ δ) = (A ⊕ x̄) ⊞ (M δ).
      const Eigen::MatrixXd map = RigidMotionTangentMap(pose_type, type, correction);
      const Eigen::VectorXd lhs = x_moved.segment(a, AmbientSize(type));
      const Eigen::VectorXd rhs = Plus(type, MoveRigidly(pose_type, type, correction, bar), map * d);
      EXPECT_LT(Minus(type, lhs, rhs).norm(), 1e-12);
      a += AmbientSize(type);
      t += TangentSize(type);
    }
    const double before = Cost(marginal, x);
    EXPECT_NEAR(Cost(moved, x_moved), before, 1e-10 * (1.0 + std::abs(before)));
  }
}

TEST(RigidMotionTest, AMovedMarginalCostsTheSameAtMovedValues) {
  CheckMotion(VariableType::kPose2, {VariableType::kPose2, VariableType::kPose2}, 1);
  CheckMotion(VariableType::kPose3,
              {VariableType::kPose3, VariableType::kPoint3, VariableType::kPose3}, 2);
}

}  // namespace
}  // namespace csslam
