// GraphProblem's one-lookup views against the Ceres problem they mirror.

#include <memory>
#include <random>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "estimator/graph_problem.h"
#include "factors/cost_functions.h"

namespace csslam {
namespace {

TEST(GraphProblemTest, ViewsAgreeWithTheCeresProblem) {
  GraphProblem problem;
  for (Key key = 0; key < 4; ++key) {
    problem.AddVariable(key, VariableType::kPose2, Eigen::Vector3d(key, 0.5 * key, 0.1));
  }
  const FactorId edge = problem.AddFactor(
      MakeRelativePoseCost(VariableType::kPose2, Eigen::Vector3d(1.0, 0.5, 0.0),
                           Eigen::Matrix3d::Identity()),
      {1, 2});
  problem.SetConstant(0, true);
  problem.SetConstant(3, true);
  problem.SetConstant(3, false);
  for (Key key = 0; key < 4; ++key) {
    const GraphProblem::VariableView view = problem.ViewVariable(key);
    EXPECT_EQ(view.data, problem.MutableData(key)) << key;
    EXPECT_EQ(view.type, VariableType::kPose2) << key;
    const bool in_ceres = problem.problem().IsParameterBlockConstant(view.data);
    EXPECT_EQ(view.constant, in_ceres) << key;
    EXPECT_EQ(problem.IsConstant(key), in_ceres) << key;
    EXPECT_EQ(in_ceres, key == 0) << key;
  }
  const GraphProblem::FactorView factor = problem.ViewFactor(edge);
  EXPECT_EQ(factor.cost, problem.problem().GetCostFunctionForResidualBlock(
                             problem.ResidualBlock(edge)));
  EXPECT_EQ(factor.cost, problem.CostFunction(edge));
  EXPECT_EQ(*factor.keys, (std::vector<Key>{1, 2}));
}

// Keys() and FactorIds() list what the problem holds, ascending, through random
// additions and removals (a removed variable takes its factors along), against sets
// kept beside it and against Ceres' own counts.
TEST(GraphProblemTest, KeysAndFactorIdsFollowAdditionsAndRemovals) {
  GraphProblem problem;
  std::set<Key> keys;
  std::set<FactorId> ids;
  std::mt19937 random(5);
  std::uniform_int_distribution<Key> pick(0, 40);
  for (int round = 0; round < 400; ++round) {
    const Key a = pick(random), b = pick(random);
    const int what = round % 5;
    if (what < 2 && !problem.HasVariable(a)) {
      problem.AddVariable(a, VariableType::kPose2, Eigen::Vector3d(a, 0.0, 0.1));
      keys.insert(a);
    } else if (what < 4 && a != b && problem.HasVariable(a) && problem.HasVariable(b)) {
      ids.insert(problem.AddFactor(
          MakeRelativePoseCost(VariableType::kPose2, Eigen::Vector3d(1.0, 0.0, 0.0),
                               Eigen::Matrix3d::Identity()),
          {a, b}));
    } else if (what == 4 && problem.HasVariable(a)) {
      for (const FactorId id : problem.FactorsOf(a)) ids.erase(id);
      problem.RemoveVariable(a);
      keys.erase(a);
    } else if (!ids.empty() && round % 7 == 0) {
      const FactorId id = *ids.begin();
      problem.RemoveFactor(id);
      ids.erase(id);
    }
    ASSERT_EQ(problem.Keys(), std::vector<Key>(keys.begin(), keys.end())) << round;
    ASSERT_EQ(problem.FactorIds(), std::vector<FactorId>(ids.begin(), ids.end())) << round;
    ASSERT_EQ(problem.problem().NumResidualBlocks(), static_cast<int>(ids.size()));
    ASSERT_EQ(problem.problem().NumParameterBlocks(), static_cast<int>(keys.size()));
  }
  EXPECT_GT(ids.size(), 5u);
}

TEST(GraphProblemTest, CountsVariablesPerType) {
  GraphProblem problem;
  problem.AddVariable(1, VariableType::kPose3, (Eigen::VectorXd(7) << 0, 0, 0, 0, 0, 0, 1).finished());
  problem.AddVariable(2, VariableType::kPoint3, Eigen::Vector3d(1, 2, 3));
  problem.AddVariable(3, VariableType::kPoint3, Eigen::Vector3d(1, 2, 4));
  EXPECT_EQ(problem.NumVariables(VariableType::kPoint3), 2);
  EXPECT_EQ(problem.NumVariables(VariableType::kPose3), 1);
  EXPECT_EQ(problem.NumVariables(VariableType::kPose2), 0);
  problem.RemoveVariable(2);
  EXPECT_EQ(problem.NumVariables(VariableType::kPoint3), 1);
  problem.RemoveVariable(3);
  EXPECT_EQ(problem.NumVariables(VariableType::kPoint3), 0);
  EXPECT_EQ(problem.NumVariables(), 1);
  EXPECT_EQ(problem.NumPoses(), 1);  // landmarks are not poses
  problem.AddVariable(4, VariableType::kPoint3, Eigen::Vector3d(0, 0, 1));
  EXPECT_EQ(problem.NumPoses(), 1);
  problem.RemoveVariable(1);
  EXPECT_EQ(problem.NumPoses(), 0);
}

TEST(GraphProblemDeathTest, ViewsOfUnknownKeysAreProgrammerErrors) {
  GraphProblem problem;
  EXPECT_DEATH(problem.ViewVariable(7), "no variable 7");
  EXPECT_DEATH(problem.ViewFactor(3), "no factor 3");
}

}  // namespace
}  // namespace csslam
