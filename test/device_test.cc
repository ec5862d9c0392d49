// Bad summaries are rejected with a reason, counted, and the device keeps answering.

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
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

}  // namespace
}  // namespace csslam
