// Every refusal of the server-side step check, on hand-built bad steps: each error
// names the step, the field and the key or edge.
#include "net/step_validator.h"

#include <functional>
#include <limits>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "datasets/vio_generator.h"
#include "offload/device.h"

namespace csslam {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

Eigen::VectorXd Pose3(double x) {
  Eigen::VectorXd v(7);
  v << x, 0, 0, 0, 0, 0, 1;
  return v;
}

Edge Odometry(std::int64_t id, Key from, Key to) {
  Edge edge;
  edge.id = id;
  edge.from = from;
  edge.to = to;
  edge.type = VariableType::kPose3;
  edge.kind = EdgeKind::kRelativePose;
  edge.measurement = Pose3(1.0);
  edge.information = Eigen::MatrixXd::Identity(6, 6) * 100.0;
  return edge;
}

Edge Pixel(std::int64_t id, Key from, Key to) {
  Edge edge;
  edge.id = id;
  edge.from = from;
  edge.to = to;
  edge.type = VariableType::kPose3;
  edge.kind = EdgeKind::kPixel;
  edge.measurement = Eigen::Vector2d(320.0, 240.0);
  edge.information = Eigen::Matrix2d::Identity();
  edge.sensor_offset = Pose3(0.1);
  edge.intrinsics = Eigen::Vector4d(500.0, 500.0, 320.0, 240.0);
  return edge;
}

// Step 0: poses 0, 1 and landmark 100; the validator has accepted it.
StepMessage FirstStep() {
  StepMessage step;
  step.step = 0;
  step.new_poses = {0, 1};
  step.file_values = {Pose3(0.0), Pose3(1.0)};
  step.new_landmarks = {100};
  step.landmark_file_values = {Eigen::Vector3d(1.0, 2.0, 3.0)};
  step.edges = {Odometry(0, 0, 1), Pixel(1, 1, 100)};
  step.held = {0, 1, 100};
  return step;
}

// Step 1: pose 2, landmark 101, an odometry edge, a loop closure, two observations.
StepMessage SecondStep() {
  StepMessage step;
  step.step = 1;
  step.new_poses = {2};
  step.file_values = {Pose3(2.0)};
  step.new_landmarks = {101};
  step.landmark_file_values = {Eigen::Vector3d(2.0, 2.0, 3.0)};
  step.edges = {Odometry(2, 1, 2), Odometry(3, 0, 2), Pixel(4, 2, 100), Pixel(5, 2, 101)};
  step.held = {1, 2, 100, 101};
  return step;
}

class StepValidatorTest : public ::testing::Test {
 protected:
  StepValidatorTest() : validator_(VariableType::kPose3, StepLimits()) {
    const StepMessage first = FirstStep();
    EXPECT_TRUE(validator_.Check(first).ok()) << validator_.Check(first).message();
    validator_.Accept(first);
  }
  // The error of SecondStep() after `edit`.
  std::string ErrorAfter(const std::function<void(StepMessage*)>& edit) const {
    StepMessage step = SecondStep();
    edit(&step);
    const Status s = validator_.Check(step);
    return s.ok() ? "ok" : s.message();
  }
  StepValidator validator_;
};

TEST_F(StepValidatorTest, AcceptsAWellFormedStream) {
  const StepMessage second = SecondStep();
  const Status s = validator_.Check(second);
  ASSERT_TRUE(s.ok()) << s.message();
  validator_.Accept(second);
  EXPECT_EQ(validator_.num_variables(), 5);
  // A step with nothing new but held keys is fine too.
  StepMessage third;
  third.step = 2;
  third.held = {2};
  EXPECT_TRUE(validator_.Check(third).ok());
}

TEST_F(StepValidatorTest, RefusesBadVariables) {
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->step = -3; }),
              HasSubstr("step -3.step: negative"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->new_poses = {1}; }),
              AllOf(HasSubstr("step 1.new_poses[0] (key 1)"), HasSubstr("already has")));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) {
                s->new_poses = {2, 2};
                s->file_values = {Pose3(2.0), Pose3(2.0)};
              }),
              AllOf(HasSubstr("step 1.new_poses[1] (key 2)"), HasSubstr("repeated")));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->new_landmarks = {2}; }),
              AllOf(HasSubstr("step 1.new_landmarks[0] (key 2)"), HasSubstr("repeated")));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->file_values.clear(); }),
              HasSubstr("step 1: 1 new poses but 0 file values"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->landmark_file_values.push_back(Eigen::VectorXd()); }),
              HasSubstr("step 1: 1 new landmarks but 2 landmark file values"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->file_values[0] = Eigen::Vector3d(1, 2, 3); }),
              HasSubstr("step 1.file_values[0]: 3 numbers, expected 7"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->file_values[0][6] = 0.5; }),
              AllOf(HasSubstr("step 1.file_values[0]"), HasSubstr("not a unit quaternion")));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->file_values[0].tail<4>().setZero(); }),
              HasSubstr("not a unit quaternion"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) {
                s->landmark_file_values[0][1] = std::numeric_limits<double>::quiet_NaN();
              }),
              HasSubstr("step 1.landmark_file_values[0][1]: not a finite number"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->file_values[0][0] = 1e30; }),
              HasSubstr("step 1.file_values[0][0]: magnitude above"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges.pop_back(); }),
              HasSubstr("step 1.new_landmarks[0] (key 101): no edge of the step observes it"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->held.push_back(77); }),
              HasSubstr("step 1.held[4]: variable 77 is not in the session"));
}

TEST_F(StepValidatorTest, RefusesEdgesOnWrongVariables) {
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[1].to = 55; }),
              HasSubstr("step 1.edges[1] edge 3 (0->55).to: variable 55 neither exists nor "
                        "is new in this step"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[1].to = 0; }),
              HasSubstr("step 1.edges[1] edge 3 (0->0): a self-loop"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[1].to = 100; }),
              HasSubstr("edge 3 (0->100).to: variable 100 is a landmark, a relative-pose "
                        "edge needs a pose"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].to = 1; }),
              HasSubstr("edge 4 (2->1).to: variable 1 is a pose, a pixel edge needs a "
                        "landmark"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].from = 101; }),
              HasSubstr("edge 4 (101->100).from: variable 101 is a landmark"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].type = VariableType::kPose2; }),
              HasSubstr("step 1.edges[0] edge 2 (1->2).type: SE2"));
}

TEST_F(StepValidatorTest, RefusesBadMeasurementsAndInformation) {
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].measurement.resize(3); }),
              HasSubstr("edge 2 (1->2).measurement: 3 numbers, expected 7"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].measurement[3] = 0.3; }),
              AllOf(HasSubstr("edge 2 (1->2).measurement"),
                    HasSubstr("not a unit quaternion")));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) {
                s->edges[0].information = Eigen::MatrixXd::Identity(3, 3);
              }),
              HasSubstr("edge 2 (1->2).information: 3x3, expected 6x6"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].information.setZero(); }),
              HasSubstr("edge 2 (1->2).information: all zero"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].information(0, 1) = 5.0; }),
              HasSubstr("edge 2 (1->2).information: not symmetric"));
  // Positive semi-definite but singular: the server's Cholesky would CHECK-fail.
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].information.setOnes(); }),
              HasSubstr("edge 4 (2->100).information: not positive definite"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].information(5, 5) = -1.0; }),
              HasSubstr("edge 2 (1->2).information: not positive definite"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) {
                s->edges[0].information(2, 2) = std::numeric_limits<double>::infinity();
              }),
              HasSubstr("edge 2 (1->2).information: not finite"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].information *= 1e30; }),
              HasSubstr("edge 2 (1->2).information: an entry of magnitude above"));
}

TEST_F(StepValidatorTest, RefusesBadSensorsAndIntrinsics) {
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].sensor_offset = Pose3(0.0); }),
              HasSubstr("edge 2 (1->2).sensor_offset: 7 numbers, expected 0"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].sensor_offset.resize(3); }),
              HasSubstr("edge 4 (2->100).sensor_offset: 3 numbers, expected 7"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].sensor_offset[6] = 3.0; }),
              HasSubstr("edge 4 (2->100).sensor_offset: quaternion of norm"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].intrinsics.resize(2); }),
              HasSubstr("edge 4 (2->100).intrinsics: 2 numbers, expected 4"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[2].intrinsics[1] = 0.0; }),
              HasSubstr("edge 4 (2->100).intrinsics: focal lengths must be positive"));
  EXPECT_THAT(ErrorAfter([](StepMessage* s) { s->edges[0].intrinsics = Eigen::Vector4d::Ones(); }),
              HasSubstr("edge 2 (1->2).intrinsics: 4 numbers, expected 0"));
  // An identity sensor may travel as an empty offset.
  EXPECT_EQ(ErrorAfter([](StepMessage* s) { s->edges[2].sensor_offset.resize(0); }), "ok");
}

TEST(StepValidator, RefusesLandmarkEdgesInAnSe2Session) {
  StepValidator validator(VariableType::kPose2, StepLimits());
  StepMessage step;
  step.step = 0;
  step.new_poses = {0};
  step.file_values = {Eigen::Vector3d::Zero()};
  step.new_landmarks = {9};
  step.landmark_file_values = {Eigen::Vector3d::Zero()};
  Edge edge = Pixel(0, 0, 9);
  edge.type = VariableType::kPose2;
  step.edges = {edge};
  EXPECT_THAT(validator.Check(step).message(),
              HasSubstr("step 0.edges[0] edge 0 (0->9).kind: a pixel edge needs SE(3) poses"));
}

TEST(StepValidator, RefusesLandmarksBeforeTheFirstPose) {
  StepValidator validator(VariableType::kPose3, StepLimits());
  StepMessage step;
  step.step = 0;
  step.new_landmarks = {9};
  step.landmark_file_values = {Eigen::Vector3d::Zero()};
  EXPECT_THAT(validator.Check(step).message(),
              HasSubstr("step 0.new_landmarks: landmarks before the session's first pose"));
}

TEST(StepValidator, RefusesAbsurdCounts) {
  StepLimits limits;
  limits.max_new_variables = 2;
  limits.max_edges = 1;
  limits.max_held = 2;
  limits.max_variables = 3;
  StepValidator validator(VariableType::kPose3, limits);
  StepMessage step = FirstStep();
  EXPECT_THAT(validator.Check(step).message(),
              HasSubstr("step 0.edges: 2 edges, at most 1"));
  step.edges.resize(1);
  EXPECT_THAT(validator.Check(step).message(), HasSubstr("step 0.held: 3 keys, at most 2"));
  step.held = {0};
  EXPECT_THAT(validator.Check(step).message(),
              HasSubstr("step 0: 3 new variables, at most 2"));
  step.new_landmarks.clear();
  step.landmark_file_values.clear();
  ASSERT_TRUE(validator.Check(step).ok()) << validator.Check(step).message();
  validator.Accept(step);
  StepMessage next;
  next.step = 1;
  next.new_poses = {5, 6};
  next.file_values = {Pose3(0), Pose3(1)};
  EXPECT_THAT(validator.Check(next).message(),
              HasSubstr("step 1: the session would hold 4 variables, at most 3"));
}

// No false refusals: every step a device forwards on real streams passes, in SE(2)
// (M3500's first 500 poses, loop closures) and SE(3) with point and pixel landmarks.
void ExpectEveryStepAccepted(const PoseGraph& graph, int poses_per_step) {
  const VariableType type = graph.pose_type();
  DeviceOptions options;
  options.window_size = 20;
  Device device(type, options);
  StepValidator validator(type, StepLimits());
  for (const Step& step : MakeSteps(graph, poses_per_step)) {
    const StepMessage message = device.AddStep(step);
    const Status s = validator.Check(message);
    ASSERT_TRUE(s.ok()) << s.message();
    validator.Accept(message);
  }
  EXPECT_EQ(validator.num_variables(), static_cast<std::int64_t>(graph.vertices.size()));
}

TEST(StepValidator, AcceptsEveryStepOfRealStreams) {
  PoseGraph m3500;
  ASSERT_TRUE(ReadG2o(std::string(CSSLAM_DATA_DIR) + "/manhattan.g2o", G2oReadOptions(),
                      &m3500).ok());
  ExpectEveryStepAccepted(m3500.Prefix(500), 10);
  Grid3dOptions grid;
  grid.poses = 200;
  ExpectEveryStepAccepted(GenerateGrid3d(grid), 7);
  for (const auto observation : {VioOptions::Observation::kPoint,
                                 VioOptions::Observation::kPixel}) {
    VioOptions vio;
    vio.num_keyframes = 60;
    vio.observation = observation;
    PoseGraph graph;
    ASSERT_TRUE(GenerateVio(vio, &graph).ok());
    ExpectEveryStepAccepted(graph, 5);
  }
}

}  // namespace
}  // namespace csslam
