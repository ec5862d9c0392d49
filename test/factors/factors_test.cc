// Jacobians of the pose factors against numeric differentiation, and the manifolds'
// invariants.

#include <memory>
#include <random>
#include <vector>

#include <ceres/autodiff_manifold.h>
#include <ceres/manifold_test_utils.h>
#include <gtest/gtest.h>

#include "datasets/pose_ops.h"
#include "factors/cost_functions.h"
#include "factors/pose_manifolds.h"
#include "factors/pose_math.h"
#include "factors/relative_pose2_cost.h"
#include "factors/relative_pose3_cost.h"
#include "factors/relative_pose_error.h"
#include "factors/sqrt_information.h"
#include "test/numeric_jacobian.h"
#include "test/random_pose.h"

namespace csslam {
namespace {

Eigen::MatrixXd RandomInformation(int n, std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::MatrixXd a = Eigen::MatrixXd::NullaryExpr(n, n, [&] { return u(*rng); });
  return a * a.transpose() + n * Eigen::MatrixXd::Identity(n, n);
}

void ExpectJacobiansMatchNumeric(VariableType type, ceres::CostFunction* cost,
                                 std::vector<Eigen::VectorXd> values) {
  std::unique_ptr<ceres::CostFunction> owned(cost);
  const std::vector<VariableType> types(values.size(), type);
  EXPECT_LT(MaxTangentJacobianError(*cost, types, values), 1e-7);
}

class FactorsTest : public ::testing::TestWithParam<VariableType> {};

TEST_P(FactorsTest, RelativePoseJacobiansMatchNumericDifferentiation) {
  const VariableType type = GetParam();
  std::mt19937 rng(7);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd a = RandomPose(type, &rng), b = RandomPose(type, &rng);
    const Eigen::VectorXd z = ComposePoses(type, BetweenPoses(type, a, b),
                                           RandomPose(type, &rng, 0.1));
    ExpectJacobiansMatchNumeric(
        type, MakeRelativePoseCost(type, z, RandomInformation(TangentSize(type), &rng)),
        {a, b});
  }
}

TEST_P(FactorsTest, RelativePoseResidualIsZeroAtTheMeasurement) {
  const VariableType type = GetParam();
  std::mt19937 rng(8);
  const Eigen::VectorXd a = RandomPose(type, &rng), b = RandomPose(type, &rng);
  std::unique_ptr<ceres::CostFunction> cost(MakeRelativePoseCost(
      type, BetweenPoses(type, a, b), RandomInformation(TangentSize(type), &rng)));
  const double* parameters[] = {a.data(), b.data()};
  Eigen::VectorXd residual(TangentSize(type));
  ASSERT_TRUE(cost->Evaluate(parameters, residual.data(), nullptr));
  EXPECT_LT(residual.norm(), 1e-12);
}

// ½‖U e‖² must equal ½ eᵀΩe (U is a root of Ω with UᵀU = Ω, not the lower factor).
TEST_P(FactorsTest, RelativePoseCostIsHalfMahalanobis) {
  const VariableType type = GetParam();
  std::mt19937 rng(9);
  const Eigen::VectorXd a = RandomPose(type, &rng), b = RandomPose(type, &rng);
  const Eigen::VectorXd z = RandomPose(type, &rng, 0.5);
  const Eigen::MatrixXd omega = RandomInformation(TangentSize(type), &rng);
  std::unique_ptr<ceres::CostFunction> cost(MakeRelativePoseCost(type, z, omega));
  const double* parameters[] = {a.data(), b.data()};
  Eigen::VectorXd residual(TangentSize(type));
  ASSERT_TRUE(cost->Evaluate(parameters, residual.data(), nullptr));
  // The error of docs/concepts.md, written out independently.
  Eigen::VectorXd e(TangentSize(type));
  if (type == VariableType::kPose2) {
    const Eigen::Rotation2Dd ra(a[2]);
    e.head<2>() = ra.inverse() * (b.head<2>() - a.head<2>()) - z.head<2>();
    e[2] = WrapAngle(b[2] - a[2] - z[2]);
  } else {
    const Eigen::Quaterniond qa(a[6], a[3], a[4], a[5]), qb(b[6], b[3], b[4], b[5]);
    const Eigen::Quaterniond qz(z[6], z[3], z[4], z[5]);
    e.head<3>() = qa.conjugate() * (b.head<3>() - a.head<3>()) - z.head<3>();
    e.tail<3>() = 2.0 * (qz * (qa.conjugate() * qb).conjugate()).vec();
  }
  EXPECT_NEAR(0.5 * residual.squaredNorm(), 0.5 * e.dot(omega * e), 1e-9);
}

TEST_P(FactorsTest, PosePriorJacobiansMatchNumericDifferentiation) {
  const VariableType type = GetParam();
  std::mt19937 rng(10);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd x = RandomPose(type, &rng);
    const Eigen::VectorXd prior = ComposePoses(type, x, RandomPose(type, &rng, 0.3));
    ExpectJacobiansMatchNumeric(
        type, MakePosePriorCost(type, prior, RandomInformation(TangentSize(type), &rng)),
        {x});
  }
}

TEST_P(FactorsTest, ManifoldInvariantsHold) {
  const VariableType type = GetParam();
  std::mt19937 rng(11);
  std::unique_ptr<ceres::Manifold> manifold = MakeManifold(type);
  std::uniform_real_distribution<double> u(-0.4, 0.4);
  for (int trial = 0; trial < 20; ++trial) {
    const Eigen::VectorXd x = RandomPose(type, &rng);
    Eigen::VectorXd delta(TangentSize(type)), other(TangentSize(type));
    for (int i = 0; i < delta.size(); ++i) delta[i] = u(rng), other[i] = u(rng);
    Eigen::VectorXd y(AmbientSize(type));
    ManifoldPlus(type, x.data(), other.data(), y.data());
    using namespace ceres;  // the macro names ceres' matchers unqualified
    const ceres::Manifold& m = *manifold;
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(m, x, delta, y, 1e-9);
  }
}

TEST_P(FactorsTest, MinusJacobianMatchesNumericAwayFromTheLinearizationPoint) {
  const VariableType type = GetParam();
  std::mt19937 rng(12);
  const int n = AmbientSize(type), m = TangentSize(type);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd x = RandomPose(type, &rng);
    Eigen::VectorXd delta(m);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    for (int i = 0; i < m; ++i) delta[i] = u(rng);
    Eigen::VectorXd y(n);
    ManifoldPlus(type, x.data(), delta.data(), y.data());
    Eigen::VectorXd d(m);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jacobian(m, n);
    MinusWithJacobian(type, y.data(), x.data(), d.data(), jacobian.data());
    EXPECT_LT((d - delta).norm(), 1e-12);
    const double h = 1e-6;
    for (int c = 0; c < n; ++c) {
      Eigen::VectorXd yp = y, ym = y;
      yp[c] += h;
      ym[c] -= h;
      Eigen::VectorXd dp(m), dm(m);
      MinusWithJacobian(type, yp.data(), x.data(), dp.data(), nullptr);
      MinusWithJacobian(type, ym.data(), x.data(), dm.data(), nullptr);
      EXPECT_LT(((dp - dm) / (2 * h) - jacobian.col(c)).norm(), 1e-6) << "column " << c;
    }
  }
}

// MinusWithTangentJacobian's Jacobian against central differences of
// ε ↦ (y ⊞ ε) ⊟ x, with y well away from x (where SE(3)'s is not the identity).
TEST_P(FactorsTest, TangentMinusJacobianMatchesNumericAwayFromTheLinearizationPoint) {
  const VariableType type = GetParam();
  std::mt19937 rng(16);
  const int m = TangentSize(type);
  for (int trial = 0; trial < 10; ++trial) {
    const Eigen::VectorXd x = RandomPose(type, &rng);
    Eigen::VectorXd delta(m);
    std::uniform_real_distribution<double> u(-0.8, 0.8);
    for (int i = 0; i < m; ++i) delta[i] = u(rng);
    Eigen::VectorXd y(AmbientSize(type));
    ManifoldPlus(type, x.data(), delta.data(), y.data());
    Eigen::VectorXd d(m);
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> jacobian(m, m);
    MinusWithTangentJacobian(type, y.data(), x.data(), d.data(), jacobian.data());
    EXPECT_LT((d - delta).norm(), 1e-12);
    const double h = 1e-6;
    for (int c = 0; c < m; ++c) {
      Eigen::VectorXd e = Eigen::VectorXd::Zero(m);
      e[c] = h;
      Eigen::VectorXd yp(y.size()), ym(y.size()), dp(m), dm(m);
      ManifoldPlus(type, y.data(), e.data(), yp.data());
      e[c] = -h;
      ManifoldPlus(type, y.data(), e.data(), ym.data());
      MinusWithJacobian(type, yp.data(), x.data(), dp.data(), nullptr);
      MinusWithJacobian(type, ym.data(), x.data(), dm.data(), nullptr);
      EXPECT_LT(((dp - dm) / (2 * h) - jacobian.col(c)).norm(), 1e-6) << "column " << c;
    }
    if (type == VariableType::kPose3) {
      // Not the identity once y has rotated away from x: the reason it exists.
      EXPECT_GT((jacobian - Eigen::MatrixXd::Identity(m, m)).norm(), 1e-3);
    }
  }
}

TEST(Pose3ManifoldTest, MinusIgnoresTheQuaternionSign) {
  std::mt19937 rng(13);
  const Eigen::VectorXd x = RandomPose(VariableType::kPose3, &rng);
  Eigen::VectorXd y = ComposePoses(VariableType::kPose3, x,
                                   RandomPose(VariableType::kPose3, &rng, 0.2));
  Eigen::VectorXd y_flipped = y;
  y_flipped.tail<4>() *= -1.0;
  Eigen::VectorXd d(6), d_flipped(6);
  MinusWithJacobian(VariableType::kPose3, y.data(), x.data(), d.data(), nullptr);
  MinusWithJacobian(VariableType::kPose3, y_flipped.data(), x.data(), d_flipped.data(),
                    nullptr);
  EXPECT_LT((d - d_flipped).norm(), 1e-12);
}

// The hand-written SE(2) Jacobians against automatic differentiation of the templated
// functor (an independent derivation), also where θ_b − θ_a − θ_ab wraps around ±π.
TEST(RelativePose2CostTest, MatchesAutomaticDifferentiationOfTheFunctor) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::VectorXd a = RandomPose(VariableType::kPose2, &rng, 50.0);
    Eigen::VectorXd b = RandomPose(VariableType::kPose2, &rng, 50.0);
    Eigen::Vector3d z(5.0 * u(rng), 5.0 * u(rng), 3.1 * u(rng));
    if (trial % 4 == 0) {  // θ_b − θ_a wraps
      a[2] = 3.0;
      b[2] = -3.0;
      z[2] = 0.28 + 1e-3 * u(rng);
    } else if (trial % 4 == 1) {  // the difference with θ_ab wraps
      a[2] = 0.1;
      b[2] = 3.0;
      z[2] = -3.0 + 1e-3 * u(rng);
    }
    const Eigen::Matrix3d sqrt_information = SqrtInformation<3>(RandomInformation(3, &rng));
    const RelativePose2Cost analytic(z, sqrt_information);
    const ceres::AutoDiffCostFunction<RelativePose2Error, 3, 3, 3> automatic(
        new RelativePose2Error(z, sqrt_information));
    const double* parameters[] = {a.data(), b.data()};
    Eigen::Vector3d r_analytic, r_automatic;
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> ja, jb, ja_auto, jb_auto;
    double* jacobians[] = {ja.data(), jb.data()};
    double* jacobians_auto[] = {ja_auto.data(), jb_auto.data()};
    ASSERT_TRUE(analytic.Evaluate(parameters, r_analytic.data(), jacobians));
    ASSERT_TRUE(automatic.Evaluate(parameters, r_automatic.data(), jacobians_auto));
    const double scale = 1.0 + ja_auto.cwiseAbs().maxCoeff();
    // Rounding differs (the products' order), not more.
    EXPECT_LT((r_analytic - r_automatic).cwiseAbs().maxCoeff(),
              1e-13 * (1.0 + r_automatic.cwiseAbs().maxCoeff()))
        << "trial " << trial;
    EXPECT_LT((ja - ja_auto).cwiseAbs().maxCoeff(), 1e-12 * scale) << "trial " << trial;
    EXPECT_LT((jb - jb_auto).cwiseAbs().maxCoeff(), 1e-12 * scale) << "trial " << trial;
    // Residuals only, and one Jacobian requested.
    Eigen::Vector3d r_only;
    ASSERT_TRUE(analytic.Evaluate(parameters, r_only.data(), nullptr));
    EXPECT_EQ(r_only, r_analytic);
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> jb_only;
    double* only_b[] = {nullptr, jb_only.data()};
    ASSERT_TRUE(analytic.Evaluate(parameters, r_only.data(), only_b));
    EXPECT_EQ(jb_only, jb);
  }
}

// The linearizations (FactorLinearizer, WindowSolver) skip the Plus Jacobian of the
// types PlusJacobianIsIdentity names; for SE(2) it is the identity, also where the
// angle wraps (points are Ceres' EuclideanManifold).
TEST(Pose2ManifoldTest, PlusJacobianIsTheIdentity) {
  ASSERT_TRUE(PlusJacobianIsIdentity(VariableType::kPose2));
  ASSERT_TRUE(PlusJacobianIsIdentity(VariableType::kPoint3));
  ASSERT_FALSE(PlusJacobianIsIdentity(VariableType::kPose3));
  const std::unique_ptr<ceres::Manifold> manifold = MakeManifold(VariableType::kPose2);
  std::mt19937 rng(3);
  for (const double angle : {0.0, 1.0, -2.5, 3.14159, -3.14159}) {
    Eigen::VectorXd x = RandomPose(VariableType::kPose2, &rng);
    x[2] = angle;
    Eigen::Matrix<double, 3, 3, Eigen::RowMajor> jacobian;
    ASSERT_TRUE(manifold->PlusJacobian(x.data(), jacobian.data()));
    EXPECT_LT((jacobian - Eigen::Matrix3d::Identity()).norm(), 1e-15) << "angle " << angle;
  }
}

// The hand-written SE(3) Jacobians are the true ambient derivatives of the functor:
// against its automatic differentiation, at unit quaternions (either sign) and off the
// unit sphere, where a tangent-only shortcut would differ.
TEST(RelativePose3CostTest, MatchesAutomaticDifferentiationOfTheFunctor) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int trial = 0; trial < 200; ++trial) {
    Eigen::VectorXd a = RandomPose(VariableType::kPose3, &rng, 50.0);
    Eigen::VectorXd b = RandomPose(VariableType::kPose3, &rng, 50.0);
    const Eigen::VectorXd z = RandomPose(VariableType::kPose3, &rng, 5.0);
    if (trial % 3 == 1) a.tail<4>() *= -1.0;
    if (trial % 3 == 2) {
      a.tail<4>() *= 1.0 + 0.3 * u(rng);
      b.tail<4>() *= 1.0 + 0.3 * u(rng);
    }
    const Eigen::Matrix<double, 6, 6> sqrt_information =
        SqrtInformation<6>(RandomInformation(6, &rng));
    const RelativePose3Cost analytic(z, sqrt_information);
    const ceres::AutoDiffCostFunction<RelativePose3Error, 6, 7, 7> automatic(
        new RelativePose3Error(z, sqrt_information));
    const double* parameters[] = {a.data(), b.data()};
    Eigen::Matrix<double, 6, 1> r_analytic, r_automatic;
    Eigen::Matrix<double, 6, 7, Eigen::RowMajor> ja, jb, ja_auto, jb_auto;
    double* jacobians[] = {ja.data(), jb.data()};
    double* jacobians_auto[] = {ja_auto.data(), jb_auto.data()};
    ASSERT_TRUE(analytic.Evaluate(parameters, r_analytic.data(), jacobians));
    ASSERT_TRUE(automatic.Evaluate(parameters, r_automatic.data(), jacobians_auto));
    // The functor's formula in doubles, vectorized otherwise than on Jets: rounding.
    EXPECT_LT((r_analytic - r_automatic).cwiseAbs().maxCoeff(),
              1e-13 * (1.0 + r_automatic.cwiseAbs().maxCoeff()))
        << "trial " << trial;
    const double scale = 1.0 + ja_auto.cwiseAbs().maxCoeff() + jb_auto.cwiseAbs().maxCoeff();
    EXPECT_LT((ja - ja_auto).cwiseAbs().maxCoeff(), 1e-12 * scale) << "trial " << trial;
    EXPECT_LT((jb - jb_auto).cwiseAbs().maxCoeff(), 1e-12 * scale) << "trial " << trial;
    Eigen::Matrix<double, 6, 7, Eigen::RowMajor> ja_only;
    double* only_a[] = {ja_only.data(), nullptr};
    Eigen::Matrix<double, 6, 1> r_only;
    ASSERT_TRUE(analytic.Evaluate(parameters, r_only.data(), only_a));
    EXPECT_EQ(ja_only, ja);
  }
}

// A random unit quaternion rotated `angle` from q (either stored sign).
Eigen::Quaterniond RotatedBy(const Eigen::Quaterniond& q, double angle, std::mt19937* rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const Eigen::Vector3d axis = Eigen::Vector3d(u(*rng), u(*rng), u(*rng)).normalized();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, axis)) * q;
}

// RelativePose3Cost's closed-form tangent Jacobians against two independent
// references: central differences of r(x ⊞ ε) (Pose3Manifold's Plus), and the ambient
// Jacobians of the functor's automatic differentiation times the Plus Jacobian. Unit
// quaternions of either sign, relative rotations and measurement errors from 0 to
// within 1e-4 of π; the residual is Evaluate's to the bit.
TEST(RelativePose3CostTest, TangentJacobiansMatchNumericAndAutomaticDifferentiation) {
  std::mt19937 rng(29);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double angles[] = {0.0, 1e-6, 0.1, 1.0, 2.5, 3.0, M_PI - 1e-2, M_PI - 1e-4};
  int trial = 0;
  for (const double angle : angles) {
    for (int repeat = 0; repeat < 8; ++repeat, ++trial) {
      Eigen::VectorXd a = RandomPose(VariableType::kPose3, &rng, 50.0);
      Eigen::VectorXd b = RandomPose(VariableType::kPose3, &rng, 50.0);
      Eigen::VectorXd z = RandomPose(VariableType::kPose3, &rng, 5.0);
      // b's rotation relative to a's, and the measurement's error, `angle` in turn.
      const Eigen::Quaterniond qa(a[6], a[3], a[4], a[5]);
      const Eigen::Quaterniond qz(z[6], z[3], z[4], z[5]);
      Eigen::Quaterniond qb = RotatedBy(qa, angle, &rng);
      if (repeat % 2 == 1) qb = qa * qz * Eigen::Quaterniond(
          Eigen::AngleAxisd(angle, Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized()));
      b.tail<4>() = qb.coeffs();
      if (repeat % 4 == 2) a.tail<4>() *= -1.0;
      if (repeat % 4 == 3) b.tail<4>() *= -1.0;
      const Eigen::Matrix<double, 6, 6> sqrt_information =
          SqrtInformation<6>(RandomInformation(6, &rng));
      const RelativePose3Cost cost(z, sqrt_information);
      Eigen::Matrix<double, 6, 1> r, r_ambient;
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> ja, jb;
      ASSERT_TRUE(cost.EvaluateTangent(a.data(), b.data(), r.data(), ja.data(), jb.data()));
      const ceres::AutoDiffCostFunction<RelativePose3Error, 6, 7, 7> automatic(
          new RelativePose3Error(z, sqrt_information));
      const double* parameters[] = {a.data(), b.data()};
      Eigen::Matrix<double, 6, 7, Eigen::RowMajor> ambient_a, ambient_b;
      double* jacobians[] = {ambient_a.data(), ambient_b.data()};
      ASSERT_TRUE(automatic.Evaluate(parameters, r_ambient.data(), jacobians));
      Eigen::Matrix<double, 6, 1> r_double;
      ASSERT_TRUE(cost.Evaluate(parameters, r_double.data(), nullptr));
      EXPECT_EQ(r, r_double) << "trial " << trial;
      Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus_a, plus_b;
      Pose3PlusJacobian(a.data(), plus_a.data());
      Pose3PlusJacobian(b.data(), plus_b.data());
      const Eigen::Matrix<double, 6, 6> chain_a = ambient_a * plus_a;
      const Eigen::Matrix<double, 6, 6> chain_b = ambient_b * plus_b;
      const double scale = 1.0 + chain_a.cwiseAbs().maxCoeff() + chain_b.cwiseAbs().maxCoeff();
      EXPECT_LT((ja - chain_a).cwiseAbs().maxCoeff(), 1e-12 * scale)
          << "trial " << trial << " angle " << angle;
      EXPECT_LT((jb - chain_b).cwiseAbs().maxCoeff(), 1e-12 * scale)
          << "trial " << trial << " angle " << angle;
      const double h = 1e-6;
      for (int block = 0; block < 2; ++block) {
        const Eigen::VectorXd& x = block == 0 ? a : b;
        const auto& analytic = block == 0 ? ja : jb;
        for (int c = 0; c < 6; ++c) {
          Eigen::Matrix<double, 6, 1> e = Eigen::Matrix<double, 6, 1>::Zero();
          e[c] = h;
          Eigen::VectorXd xp(7), xm(7);
          ManifoldPlus(VariableType::kPose3, x.data(), e.data(), xp.data());
          e[c] = -h;
          ManifoldPlus(VariableType::kPose3, x.data(), e.data(), xm.data());
          Eigen::Matrix<double, 6, 1> rp, rm;
          ASSERT_TRUE(block == 0 ? cost.EvaluateTangent(xp.data(), b.data(), rp.data(),
                                                        nullptr, nullptr)
                                 : cost.EvaluateTangent(a.data(), xp.data(), rp.data(),
                                                        nullptr, nullptr));
          ASSERT_TRUE(block == 0 ? cost.EvaluateTangent(xm.data(), b.data(), rm.data(),
                                                        nullptr, nullptr)
                                 : cost.EvaluateTangent(a.data(), xm.data(), rm.data(),
                                                        nullptr, nullptr));
          const Eigen::Matrix<double, 6, 1> numeric = (rp - rm) / (2.0 * h);
          EXPECT_LT((numeric - analytic.col(c)).cwiseAbs().maxCoeff(), 1e-6 * scale)
              << "trial " << trial << " block " << block << " column " << c;
        }
      }
      // One block alone: the same values.
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> jb_only;
      ASSERT_TRUE(cost.EvaluateTangent(a.data(), b.data(), r.data(), nullptr, jb_only.data()));
      EXPECT_EQ(jb_only, jb);
    }
  }
}

// The hand-written SE(3) Plus Jacobian against Ceres' automatic differentiation of
// the templated Plus, at unit and non-unit quaternions.
TEST(Pose3ManifoldTest, PlusJacobianMatchesAutomaticDifferentiation) {
  const std::unique_ptr<ceres::Manifold> manifold = MakeManifold(VariableType::kPose3);
  const ceres::AutoDiffManifold<Pose3Manifold, 7, 6> automatic;
  std::mt19937 rng(19);
  for (int trial = 0; trial < 50; ++trial) {
    Eigen::VectorXd x = RandomPose(VariableType::kPose3, &rng, 10.0);
    if (trial % 2 == 1) x.tail<4>() *= 1.7;
    Eigen::Matrix<double, 7, 6, Eigen::RowMajor> j, j_auto;
    ASSERT_TRUE(manifold->PlusJacobian(x.data(), j.data()));
    ASSERT_TRUE(automatic.PlusJacobian(x.data(), j_auto.data()));
    EXPECT_LT((j - j_auto).cwiseAbs().maxCoeff(), 1e-15) << "trial " << trial;
    Eigen::Matrix<double, 6, 7, Eigen::RowMajor> m, m_auto;
    ASSERT_TRUE(manifold->MinusJacobian(x.data(), m.data()));
    ASSERT_TRUE(automatic.MinusJacobian(x.data(), m_auto.data()));
    EXPECT_LT((m - m_auto).cwiseAbs().maxCoeff(), 1e-14) << "trial " << trial;
  }
}

// SE(3)'s closed-form tangent Minus Jacobian (the inverse left Jacobian of SO(3))
// against two independent computations: the chain rule through Jets, MinusWithJacobian's
// ambient derivative times the Plus Jacobian, and central differences of
// ε ↦ (y ⊞ ε) ⊟ x. At rotations between y and x from 1e-9 rad to within 1e-4 of π
// (the series and the closed form on both sides of their switch), either stored sign
// of y's quaternion, and off the unit sphere.
TEST(Pose3ManifoldTest, TangentMinusJacobianMatchesTheChainRuleAndNumericUpToPi) {
  std::mt19937 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double angles[] = {1e-9, 1e-5, 3e-3, 9.99e-3, 1.001e-2, 0.2, 1.0,
                           2.0,  3.0,  3.1,  3.14,    M_PI - 1e-3, M_PI - 1e-4};
  int trial = 0;
  for (const double angle : angles) {
    for (int repeat = 0; repeat < 6; ++repeat, ++trial) {
      const Eigen::VectorXd x = RandomPose(VariableType::kPose3, &rng, 20.0);
      Eigen::VectorXd delta(6);
      Eigen::Vector3d axis(u(rng), u(rng), u(rng));
      axis.normalize();
      delta << 5.0 * u(rng), 5.0 * u(rng), 5.0 * u(rng), angle * axis;
      Eigen::VectorXd y(7);
      ManifoldPlus(VariableType::kPose3, x.data(), delta.data(), y.data());
      if (repeat % 3 == 1) y.tail<4>() *= -1.0;
      if (repeat % 3 == 2) y.tail<4>() *= 1.0 + 0.3 * u(rng);
      Eigen::Matrix<double, 6, 1> d, d_chain;
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> jacobian;
      MinusWithTangentJacobian(VariableType::kPose3, y.data(), x.data(), d.data(),
                               jacobian.data());
      EXPECT_LT((d - delta).norm(), 1e-9) << "trial " << trial;
      Eigen::Matrix<double, 6, 7, Eigen::RowMajor> ambient;
      MinusWithJacobian(VariableType::kPose3, y.data(), x.data(), d_chain.data(),
                        ambient.data());
      Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus;
      Pose3PlusJacobian(y.data(), plus.data());
      const Eigen::Matrix<double, 6, 6> chain = ambient * plus;
      // The same formula in doubles and on Jets (vectorized otherwise): rounding.
      EXPECT_LT((d - d_chain).cwiseAbs().maxCoeff(), 1e-15 * (1.0 + d.cwiseAbs().maxCoeff()))
          << "trial " << trial;
      EXPECT_LT((jacobian - chain).cwiseAbs().maxCoeff(), 1e-12)
          << "trial " << trial << " angle " << angle;
      const double h = 1e-6;
      for (int c = 0; c < 6; ++c) {
        Eigen::Matrix<double, 6, 1> e = Eigen::Matrix<double, 6, 1>::Zero();
        e[c] = h;
        Eigen::VectorXd yp(7), ym(7);
        Eigen::Matrix<double, 6, 1> dp, dm;
        ManifoldPlus(VariableType::kPose3, y.data(), e.data(), yp.data());
        e[c] = -h;
        ManifoldPlus(VariableType::kPose3, y.data(), e.data(), ym.data());
        MinusWithJacobian(VariableType::kPose3, yp.data(), x.data(), dp.data(), nullptr);
        MinusWithJacobian(VariableType::kPose3, ym.data(), x.data(), dm.data(), nullptr);
        EXPECT_LT(((dp - dm) / (2 * h) - jacobian.col(c)).cwiseAbs().maxCoeff(), 1e-6)
            << "trial " << trial << " angle " << angle << " column " << c;
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(BothManifolds, FactorsTest,
                         ::testing::Values(VariableType::kPose2, VariableType::kPose3),
                         [](const auto& info) {
                           return std::string(VariableTypeName(info.param));
                         });

}  // namespace
}  // namespace csslam
