// GraphProblem's one-lookup views against the Ceres problem they mirror.

#include <memory>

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
}

TEST(GraphProblemDeathTest, ViewsOfUnknownKeysAreProgrammerErrors) {
  GraphProblem problem;
  EXPECT_DEATH(problem.ViewVariable(7), "no variable 7");
  EXPECT_DEATH(problem.ViewFactor(3), "no factor 3");
}

}  // namespace
}  // namespace csslam
