// Bad summaries are rejected with a reason, counted, and the device keeps answering.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "estimator/marginal_prior_cost.h"
#include "estimator/marginalization.h"
#include "estimator/sparsification.h"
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
    // The reason's kind is an enum (what callers branch on), its name the message's
    // prefix.
    EXPECT_NE(outcome.rejection, RejectionReason::kNone);
    EXPECT_EQ(outcome.reason.rfind(RejectionReasonName(outcome.rejection), 0), 0u)
        << RejectionReasonName(outcome.rejection) << " vs " << outcome.reason;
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

// Only a landmark the device holds may come without a value (a pose never does).
TEST_F(BadSummaryTest, SeparatorPoseWithoutAValueIsRejected) {
  SummaryMessage bad = good_;
  bad.separator_values.back() = Eigen::VectorXd();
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
// measurement and information, and each prior's Λ, g and point.
std::int64_t HeldBytes(const Device& device) {
  const GraphProblem& problem = device.problem();
  std::int64_t doubles = 0;
  for (const Key key : problem.Keys()) doubles += AmbientSize(problem.Type(key));
  for (const FactorId id : problem.FactorIds()) {
    const ceres::CostFunction* cost = problem.CostFunction(id);
    if (dynamic_cast<const MarginalPriorCost*>(cost) == nullptr) {
      doubles += 3 + 9;  // an SE(2) edge
      continue;
    }
    std::int64_t tangent = 0, ambient = 0;
    for (const Key key : problem.FactorKeys(id)) {
      tangent += TangentSize(problem.Type(key));
      ambient += AmbientSize(problem.Type(key));
    }
    doubles += tangent * (tangent + 1) + ambient;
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

// At its memory bound the device marginalizes a loop-closure package's historic poses
// before the last summary's separators and the poses newer than it: those are what the
// server's next summary names without a value (its model of what the device holds),
// and dropping one of them had that summary refused as "missing separator".
TEST(DeviceMemoryTest, AtTheBoundThePackagesPosesGoBeforeTheSeparators) {
  ManhattanOptions world;
  world.poses = 200;
  world.grid_size = 6;
  world.loop_closure_probability = 0.0;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(world), 5);
  DeviceOptions options;
  options.window_size = 20;
  options.max_variables = 30;
  Device device(VariableType::kPose2, options);
  ServerOptions server_options;
  server_options.separator_size = 20;
  Server server(VariableType::kPose2, server_options);
  for (int k = 0; k < 8; ++k) {
    server.OnStep(device.AddStep(steps[k]));
    device.Solve(steps[k]);
  }
  const SummaryMessage summary = *server.RunCycle();
  ASSERT_TRUE(device.ApplySummary(summary).applied);
  const std::set<Key> separators(summary.separators.begin(), summary.separators.end());
  ASSERT_EQ(separators.size(), 20u);

  // A package of ten historic poses (not held), with a prior that determines them.
  LoopClosurePackage package;
  package.step = 8;
  for (int k = 0; k < 2; ++k) {
    for (size_t i = 0; i < steps[k].new_poses.size(); ++i) {
      ASSERT_FALSE(device.problem().HasVariable(steps[k].new_poses[i]));
      package.variables.push_back(steps[k].new_poses[i]);
      package.values.push_back(steps[k].file_values[i]);
    }
  }
  LinearizedMarginal& prior = package.prior;
  prior.keys = package.variables;
  prior.types.assign(prior.keys.size(), VariableType::kPose2);
  prior.linearization_point.resize(3 * prior.keys.size());
  for (size_t i = 0; i < prior.keys.size(); ++i) {
    prior.linearization_point.segment<3>(3 * i) = package.values[i];
  }
  prior.information = Eigen::MatrixXd::Identity(3 * prior.keys.size(), 3 * prior.keys.size());
  prior.gradient = Eigen::VectorXd::Zero(3 * prior.keys.size());
  ASSERT_TRUE(device.ApplyLoopClosure(package).applied);

  // 20 separators + 10 package poses + 5 new ones > 30: marginalize down to 27.
  server.OnStep(device.AddStep(steps[8]));
  device.Solve(steps[8]);
  for (const Key key : separators) EXPECT_TRUE(device.problem().HasVariable(key)) << key;
  for (const Key key : steps[8].new_poses) EXPECT_TRUE(device.problem().HasVariable(key));
  int package_poses_held = 0;
  for (const Key key : package.variables) package_poses_held += device.problem().HasVariable(key);
  EXPECT_EQ(package_poses_held, 2);
  // The server's next summary is applied, its separators held or reloaded.
  server.OnStep(device.AddStep(steps[9]));
  device.Solve(steps[9]);
  const SummaryOutcome next = device.ApplySummary(*server.RunCycle());
  EXPECT_TRUE(next.applied) << next.reason;
}

// Prior factors (MarginalPriorCost) of `problem` by their keys.
std::multimap<std::vector<Key>, FactorId> PriorFactors(const GraphProblem& problem) {
  std::multimap<std::vector<Key>, FactorId> priors;
  for (const FactorId id : problem.FactorIds()) {
    if (dynamic_cast<const MarginalPriorCost*>(problem.CostFunction(id)) != nullptr) {
      priors.emplace(problem.FactorKeys(id), id);
    }
  }
  return priors;
}

// ‖r‖² of `cost` on `keys` at `problem`'s values, each pose moved by `delta`.
double SquaredResidual(const ceres::CostFunction& cost, const GraphProblem& problem,
                       const std::vector<Key>& keys, double delta) {
  std::vector<Eigen::VectorXd> values;
  for (const Key key : keys) {
    Eigen::VectorXd value = problem.Value(key);
    value += delta * Eigen::VectorXd::LinSpaced(value.size(), 1.0, 2.0);
    values.push_back(value);
  }
  std::vector<const double*> blocks;
  for (const Eigen::VectorXd& value : values) blocks.push_back(value.data());
  Eigen::VectorXd residual(cost.num_residuals());
  EXPECT_TRUE(cost.Evaluate(blocks.data(), residual.data(), nullptr));
  return residual.squaredNorm();
}

// With max_local_prior_dimension, the fixed-lag device's prior on a blanket wider than
// the cap is the Chow-Liu tree of the dense marginal: checked at the first local
// marginalization against the marginal computed anew from the same edges and values
// (MarginalizeDense on a separate problem, then Sparsify), and every prior the device
// makes afterwards is a piece (at most two variables) or dense within the cap.
TEST(DeviceMemoryTest, CappedLocalPriorIsTheChowLiuTreeOfTheDenseMarginal) {
  ManhattanOptions world;
  world.poses = 400;
  world.grid_size = 3;  // loops from the start: the first blanket is wide
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(world), 5);
  DeviceOptions options;
  options.mode = DeviceOptions::Mode::kFixedLag;
  options.window_size = 20;
  options.max_local_prior_dimension = 6;
  Device device(VariableType::kPose2, options);
  std::vector<Edge> edges;
  size_t k = 0;
  std::map<Key, Eigen::VectorXd> before;
  for (; k < steps.size(); ++k) {
    before.clear();
    for (const Key key : device.problem().Keys()) before[key] = device.problem().Value(key);
    device.AddStep(steps[k]);
    edges.insert(edges.end(), steps[k].edges.begin(), steps[k].edges.end());
    if (!PriorFactors(device.problem()).empty()) break;
    device.Solve(steps[k]);
  }
  ASSERT_LT(k, steps.size());
  // The reference: every variable held before the step or added by it, at the
  // device's values, the gauge constant, and every edge among them.
  const GraphProblem& held = device.problem();
  GraphProblem reference;
  std::vector<Key> dropped;
  for (const auto& [key, value] : before) {
    if (!held.HasVariable(key)) dropped.push_back(key);
    reference.AddVariable(key, VariableType::kPose2, value);
  }
  for (const Key key : held.Keys()) {
    if (!reference.HasVariable(key)) {
      reference.AddVariable(key, VariableType::kPose2, held.Value(key));
    }
  }
  reference.SetConstant(steps[0].new_poses.front(), true);
  ASSERT_EQ(dropped.size(), 5u);
  const std::set<Key> dropped_set(dropped.begin(), dropped.end());
  std::set<Key> blanket;
  std::vector<FactorId> factors;
  for (const Edge& edge : edges) {
    if (!reference.HasVariable(edge.from) || !reference.HasVariable(edge.to)) continue;
    const FactorId id = reference.AddEdge(edge);
    if (dropped_set.count(edge.from) + dropped_set.count(edge.to) == 0) continue;
    factors.push_back(id);
    for (const Key key : {edge.from, edge.to}) {
      if (dropped_set.count(key) == 0) blanket.insert(key);
    }
  }
  LinearizedMarginal dense;
  ASSERT_TRUE(MarginalizeDense(reference, factors, dropped,
                               std::vector<Key>(blanket.begin(), blanket.end()), &dense)
                  .ok());
  ASSERT_GT(dense.TangentDimension(), 6) << "the cap is not exceeded: no test";
  std::vector<LinearizedMarginal> pieces;
  ASSERT_TRUE(Sparsify(dense, SparsificationMethod::kChowLiuTree, SparsificationOptions(),
                       &pieces)
                  .ok());
  std::multimap<std::vector<Key>, FactorId> priors = PriorFactors(held);
  ASSERT_EQ(priors.size(), pieces.size());
  for (const LinearizedMarginal& piece : pieces) {
    const auto it = priors.find(piece.keys);
    ASSERT_NE(it, priors.end());
    const std::unique_ptr<ceres::CostFunction> expected(
        MakeMarginalCost(piece, options.prior_rank_threshold));
    ASSERT_NE(expected, nullptr);
    for (const double delta : {0.0, 1e-3, 0.05}) {
      const double want = SquaredResidual(*expected, held, piece.keys, delta);
      const double got =
          SquaredResidual(*held.CostFunction(it->second), held, piece.keys, delta);
      EXPECT_NEAR(got, want, 1e-9 * (1.0 + want)) << "delta " << delta;
    }
    priors.erase(it);
  }
  // From then on: pieces or dense priors within the cap.
  for (++k; k < steps.size(); ++k) {
    device.Solve(steps[k - 1]);
    device.AddStep(steps[k]);
    for (const auto& [keys, id] : PriorFactors(device.problem())) {
      EXPECT_LE(keys.size(), 2u) << "step " << k;
    }
    ASSERT_EQ(device.EstimatorBytes(), HeldBytes(device)) << "step " << k;
  }
}

// Without a cap reached, the capped device is the uncapped one.
TEST(DeviceMemoryTest, CapAboveEveryBlanketChangesNothing) {
  ManhattanOptions world;
  world.poses = 600;
  world.grid_size = 8;
  const std::vector<Step> steps = MakeSteps(GenerateManhattan(world), 5);
  DeviceOptions options;
  options.mode = DeviceOptions::Mode::kFixedLag;
  options.window_size = 20;
  options.max_local_prior_dimension = 0;
  Device plain(VariableType::kPose2, options);
  options.max_local_prior_dimension = 3 * 20;
  Device capped(VariableType::kPose2, options);
  for (const Step& step : steps) {
    plain.AddStep(step);
    capped.AddStep(step);
    const StepAnswer a = plain.Solve(step);
    const StepAnswer b = capped.Solve(step);
    for (const auto& [key, value] : a.new_poses) {
      ASSERT_EQ(b.new_poses.at(key), value) << "pose " << key;
    }
  }
}

// The window solver's options by manifold: what is unset (or measured on one manifold
// only) is chosen by the pose type; what is set is taken as given.
TEST(DeviceSolverOptionsForTest, UnsetChoicesFollowTheManifoldAndSetOnesAreKept) {
  DeviceOptions options;
  const DeviceSolverOptions se2 = DeviceSolverOptionsFor(VariableType::kPose2, options);
  const DeviceSolverOptions se3 = DeviceSolverOptionsFor(VariableType::kPose3, options);
  EXPECT_EQ(se2.inline_relinearization, InlineRelinearization::kStopAndResolve);
  EXPECT_EQ(se3.inline_relinearization, InlineRelinearization::kRecenter);
  // The floor on the core's condensed prior comes with kAllDirections (SE(3)'s default).
  EXPECT_EQ(se2.condensed_prior_floor, 0.0);
  EXPECT_EQ(se3.condensed_prior_floor, options.summary_prior_floor);
  EXPECT_TRUE(se2.relinearize_core_after_summary);
  EXPECT_FALSE(se3.relinearize_core_after_summary);
  EXPECT_EQ(se3.relinearize_rotation_rad, options.relinearize_rotation_rad);

  for (const InlineRelinearization chosen :
       {InlineRelinearization::kResolve, InlineRelinearization::kStopAndResolve,
        InlineRelinearization::kRecenter}) {
    options.inline_relinearization = chosen;
    EXPECT_EQ(DeviceSolverOptionsFor(VariableType::kPose2, options).inline_relinearization,
              chosen);
    EXPECT_EQ(DeviceSolverOptionsFor(VariableType::kPose3, options).inline_relinearization,
              chosen);
  }
  options.summary_prior_floor_scope = FloorScope::kInformedDirections;
  EXPECT_EQ(DeviceSolverOptionsFor(VariableType::kPose3, options).condensed_prior_floor, 0.0);
  options.summary_prior_floor_scope = FloorScope::kAllDirections;
  options.summary_prior_floor = 0.01;
  EXPECT_EQ(DeviceSolverOptionsFor(VariableType::kPose2, options).condensed_prior_floor, 0.01);
}

}  // namespace
}  // namespace csslam
