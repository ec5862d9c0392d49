// Bad summaries are rejected with a reason, counted, and the device keeps answering.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "factors/linear_prior_cost.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {
namespace {

class BadSummaryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ManhattanOptions options;
    options.poses = 200;
    options.grid_size = 6;
    // Odometry only: ties between separators and new poses are then exactly the
    // chain's, so the disconnected case below is unambiguous.
    options.loop_closure_probability = 0.0;
    steps_ = MakeSteps(GenerateManhattan(options), 5);
    DeviceOptions device_options;
    device_options.window_size = 20;
    device_ = std::make_unique<Device>(VariableType::kPose2, device_options);
    ServerOptions server_options;
    server_options.separator_size = 20;
    Server server(VariableType::kPose2, server_options);
    for (int k = 0; k < 20; ++k) {
      server.OnStep(device_->AddStep(steps_[k]));
      device_->Solve(steps_[k]);
    }
    good_ = *server.RunCycle();
    ASSERT_FALSE(good_.marginal.empty());
    // The device moves on two steps before the summary arrives.
    for (int k = 20; k < 22; ++k) {
      device_->AddStep(steps_[k]);
      device_->Solve(steps_[k]);
    }
    next_step_ = 22;
  }

  // Rejects `summary` with a reason containing `phrase`, and still answers a step.
  void ExpectRejected(const SummaryMessage& summary, const std::string& phrase) {
    const int rejected = device_->summaries_rejected();
    const SummaryOutcome outcome = device_->ApplySummary(summary);
    EXPECT_FALSE(outcome.applied);
    EXPECT_NE(outcome.reason.find(phrase), std::string::npos) << outcome.reason;
    EXPECT_EQ(device_->summaries_rejected(), rejected + 1);
    const Step& step = steps_[next_step_++];
    device_->AddStep(step);
    const StepAnswer answer = device_->Solve(step);
    ASSERT_EQ(answer.new_poses.size(), step.new_poses.size());
    for (const auto& [key, value] : answer.new_poses) EXPECT_TRUE(value.allFinite());
  }

  std::vector<Step> steps_;
  std::unique_ptr<Device> device_;
  SummaryMessage good_;
  int next_step_ = 0;
};

TEST_F(BadSummaryTest, NonFiniteInformationIsRejected) {
  SummaryMessage bad = good_;
  bad.marginal.information(0, 0) = std::numeric_limits<double>::quiet_NaN();
  ExpectRejected(bad, "non-finite");
}

TEST_F(BadSummaryTest, NonFiniteValueIsRejected) {
  SummaryMessage bad = good_;
  bad.separator_values[3][1] = std::numeric_limits<double>::infinity();
  ExpectRejected(bad, "non-finite");
}

TEST_F(BadSummaryTest, UnknownSeparatorIsRejected) {
  SummaryMessage bad = good_;
  bad.separators.back() = 987654;
  ExpectRejected(bad, "missing separator");
}

TEST_F(BadSummaryTest, MarginalOnANonSeparatorIsRejected) {
  SummaryMessage bad = good_;
  bad.marginal.keys[0] = 987654;
  ExpectRejected(bad, "unknown separator");
}

TEST_F(BadSummaryTest, IndefiniteInformationIsRejected) {
  SummaryMessage bad = good_;
  bad.marginal.information -=
      2.0 * bad.marginal.information.norm() *
      Eigen::MatrixXd::Identity(bad.marginal.information.rows(),
                                bad.marginal.information.cols());
  ExpectRejected(bad, "not positive semi-definite");
}

TEST_F(BadSummaryTest, MarginalNamingAVariableTwiceIsRejected) {
  SummaryMessage bad = good_;
  bad.marginal.keys.push_back(bad.marginal.keys[0]);
  bad.marginal.types.push_back(bad.marginal.types[0]);
  ExpectRejected(bad, "names a variable twice");
}

// Edges the device would CHECK-fail on when it builds their cost: a self-loop, and an
// information matrix that is positive semi-definite with a positive diagonal but
// singular (no Cholesky factor).
TEST_F(BadSummaryTest, SelfLoopAndSingularInformationEdgesAreRejected) {
  const Key a = good_.separators[0];
  const Key b = good_.separators[1];
  Edge edge;
  edge.from = a;
  edge.to = a;
  edge.type = VariableType::kPose2;
  edge.measurement = Eigen::Vector3d(1.0, 0.0, 0.0);
  edge.information = Eigen::Matrix3d::Identity();
  SummaryMessage bad = good_;
  bad.reloaded_edges.push_back(edge);
  ExpectRejected(bad, "self-loop");
  edge.to = b;
  edge.information << 1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0;
  bad = good_;
  bad.reloaded_edges.push_back(edge);
  ExpectRejected(bad, "singular information");
}

TEST_F(BadSummaryTest, MismatchedSizesAreRejected) {
  SummaryMessage bad = good_;
  bad.marginal.gradient.conservativeResize(bad.marginal.gradient.size() - 1);
  ExpectRejected(bad, "malformed");
}

TEST_F(BadSummaryTest, StaleSummaryIsRejected) {
  ASSERT_TRUE(device_->ApplySummary(good_).applied);
  ExpectRejected(good_, "stale");
}

TEST_F(BadSummaryTest, SeparatorsNotTiedToTheNewestPosesAreRejected) {
  SummaryMessage bad = good_;
  // Keep only the older half of the separators: no factor reaches the poses that
  // arrived after the summary's step.
  const size_t half = bad.separators.size() / 2;
  bad.separators.resize(half);
  bad.separator_values.resize(half);
  bad.marginal = LinearizedMarginal();
  ExpectRejected(bad, "disconnected");
}

TEST_F(BadSummaryTest, GoodSummaryIsAppliedAndBoundsTheWindow) {
  const SummaryOutcome outcome = device_->ApplySummary(good_);
  ASSERT_TRUE(outcome.applied) << outcome.reason;
  EXPECT_EQ(device_->summaries_applied(), 1);
  // Separators plus the two steps newer than the summary.
  EXPECT_EQ(device_->problem().NumVariables(), 20 + 2 * 5);
}

// Bytes of what `device` holds, counted from its problem alone: values, the edges'
// measurement and information, and each prior's square root, offset and point.
std::int64_t HeldBytes(const Device& device) {
  const GraphProblem& problem = device.problem();
  std::int64_t doubles = 0;
  for (const Key key : problem.Keys()) doubles += AmbientSize(problem.Type(key));
  for (const FactorId id : problem.FactorIds()) {
    const ceres::CostFunction* cost = problem.CostFunction(id);
    if (dynamic_cast<const LinearPriorCost*>(cost) == nullptr) {
      doubles += 3 + 9;  // an SE(2) edge
      continue;
    }
    std::int64_t tangent = 0, ambient = 0;
    for (const Key key : problem.FactorKeys(id)) {
      tangent += TangentSize(problem.Type(key));
      ambient += AmbientSize(problem.Type(key));
    }
    doubles += cost->num_residuals() * (tangent + 1) + ambient;
  }
  return doubles * static_cast<std::int64_t>(sizeof(double));
}

// The fixed-lag device marginalizes its oldest poses every step into a prior that the
// next step's marginalization consumes: its bytes are those of the window it holds,
// not of every prior it ever made (the count once grew with the run: 12.5 MB at
// 3,500 poses, 33.8 MB at 20,000, against ~0.3 MB held).
TEST(DeviceMemoryTest, FixedLagBytesAreWhatTheWindowHolds) {
  ManhattanOptions world;
  world.poses = 1500;
  world.grid_size = 12;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(world), 5);
  DeviceOptions options;
  options.mode = DeviceOptions::Mode::kFixedLag;
  options.window_size = 30;
  Device device(VariableType::kPose2, options);
  std::int64_t max_first_half = 0, max_second_half = 0;
  for (size_t k = 0; k < steps.size(); ++k) {
    device.AddStep(steps[k]);
    device.Solve(steps[k]);
    ASSERT_EQ(device.EstimatorBytes(), HeldBytes(device)) << "step " << k;
    std::int64_t& max = 2 * k < steps.size() ? max_first_half : max_second_half;
    max = std::max(max, device.EstimatorBytes());
  }
  EXPECT_LE(device.problem().NumVariables(), 30);
  // The window's bound: W values, its edges and one prior on at most W poses.
  const std::int64_t n = 3 * 30;
  const std::int64_t bound =
      8 * (30 * 3 + device.problem().NumFactors() * 12 + n * (n + 1) + 30 * 3);
  EXPECT_LE(max_second_half, 2 * bound);
  EXPECT_LE(max_second_half, 2 * max_first_half);
}

}  // namespace
}  // namespace csslam
