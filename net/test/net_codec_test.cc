// Round trip of every message through its protobuf form, and each malformed field
// refused with an error naming it.
#include "net/codec.h"

#include <cmath>
#include <limits>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace csslam {
namespace {

using ::testing::HasSubstr;

Eigen::MatrixXd Symmetric(int n, double seed) {
  Eigen::MatrixXd a(n, n);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) a(i, j) = std::sin(seed + 3 * i + j);
  }
  // Symmetric to the bit (the codec sends the upper triangle): with FMA a product's two
  // triangles can differ in the last place.
  const Eigen::MatrixXd product = a * a.transpose() + Eigen::MatrixXd::Identity(n, n);
  return 0.5 * (product + product.transpose());
}

Eigen::VectorXd Numbers(int n, double seed) {
  Eigen::VectorXd v(n);
  for (int i = 0; i < n; ++i) v[i] = std::cos(seed + i) * 10.0;
  return v;
}

Edge MakeEdge(std::int64_t id, Key from, Key to) {
  Edge edge;
  edge.id = id;
  edge.from = from;
  edge.to = to;
  edge.type = VariableType::kPose2;
  edge.measurement = Numbers(3, id);
  edge.information = Symmetric(3, id);
  return edge;
}

LinearizedMarginal MakeMarginal(const std::vector<Key>& keys, double seed) {
  LinearizedMarginal m;
  m.keys = keys;
  m.types.assign(keys.size(), VariableType::kPose2);
  const int n = 3 * static_cast<int>(keys.size());
  m.linearization_point = Numbers(n, seed);
  m.information = Symmetric(n, seed);
  m.gradient = Numbers(n, seed + 1);
  return m;
}

StepMessage MakeStep() {
  StepMessage step;
  step.step = 7;
  step.new_poses = {70, 71};
  step.edges = {MakeEdge(1, 69, 70), MakeEdge(2, 70, 71), MakeEdge(3, 3, 71)};
  // A pixel observation of a landmark, with its sensor offset and intrinsics.
  Edge pixel = MakeEdge(4, 71, 5000);
  pixel.type = VariableType::kPose3;
  pixel.kind = EdgeKind::kPixel;
  pixel.measurement = Numbers(2, 4.0);
  pixel.information = Symmetric(2, 4.0);
  pixel.sensor_offset = Numbers(7, 5.0);
  pixel.intrinsics = Numbers(4, 6.0);
  step.edges.push_back(pixel);
  step.file_values = {Numbers(3, 1), Numbers(3, 2)};
  step.new_landmarks = {5000};
  step.landmark_file_values = {Numbers(3, 7.0)};
  step.held = {60, 61, 69, 70, 71, 5000};
  return step;
}

SummaryMessage MakeSummary() {
  SummaryMessage s;
  s.kind = SummaryMessage::Kind::kMarginal;
  s.server_step = 12;
  s.separators = {5, 6, 7};
  s.separator_values = {Numbers(3, 5), Numbers(3, 6), Numbers(3, 7)};
  s.marginal = MakeMarginal({5, 6}, 0.5);
  s.sparse_priors = {MakeMarginal({5}, 1.5), MakeMarginal({6, 7}, 2.5)};
  s.reloaded = {7};
  s.reloaded_edges = {MakeEdge(9, 6, 7)};
  return s;
}

LoopClosurePackage MakePackage() {
  LoopClosurePackage p;
  p.step = 30;
  p.edges = {MakeEdge(11, 3, 300)};
  p.variables = {3};
  p.values = {Numbers(3, 3)};
  p.prior = MakeMarginal({3}, 4.0);
  return p;
}

void ExpectEqual(const Edge& a, const Edge& b) {
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.from, b.from);
  EXPECT_EQ(a.to, b.to);
  EXPECT_EQ(a.type, b.type);
  EXPECT_EQ(a.measurement, b.measurement);
  EXPECT_EQ(a.information, b.information);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(a.sensor_offset, b.sensor_offset);
  EXPECT_EQ(a.intrinsics, b.intrinsics);
}

void ExpectEqual(const std::vector<Edge>& a, const std::vector<Edge>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) ExpectEqual(a[i], b[i]);
}

void ExpectEqual(const LinearizedMarginal& a, const LinearizedMarginal& b) {
  EXPECT_EQ(a.keys, b.keys);
  EXPECT_EQ(a.types, b.types);
  EXPECT_EQ(a.linearization_point, b.linearization_point);
  EXPECT_EQ(a.information, b.information);
  EXPECT_EQ(a.gradient, b.gradient);
}

// Through bytes, as on the wire.
template <typename Proto>
Proto ThroughBytes(const Proto& in) {
  std::string bytes;
  EXPECT_TRUE(in.SerializeToString(&bytes));
  Proto out;
  EXPECT_TRUE(out.ParseFromString(bytes));
  return out;
}

TEST(NetCodecTest, StepRoundTripsEveryField) {
  const StepMessage step = MakeStep();
  v1::Step proto;
  ToProto(step, &proto);
  StepMessage back;
  const Status s = FromProto(ThroughBytes(proto), CodecLimits(), &back);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(back.step, step.step);
  EXPECT_EQ(back.new_poses, step.new_poses);
  ExpectEqual(back.edges, step.edges);
  ASSERT_EQ(back.file_values.size(), step.file_values.size());
  for (size_t i = 0; i < step.file_values.size(); ++i) {
    EXPECT_EQ(back.file_values[i], step.file_values[i]);
  }
  EXPECT_EQ(back.new_landmarks, step.new_landmarks);
  ASSERT_EQ(back.landmark_file_values.size(), step.landmark_file_values.size());
  EXPECT_EQ(back.landmark_file_values[0], step.landmark_file_values[0]);
  EXPECT_EQ(back.held, step.held);
}

TEST(NetCodecTest, SummaryRoundTripsEveryField) {
  const SummaryMessage summary = MakeSummary();
  v1::Summary proto;
  ToProto(summary, &proto);
  SummaryMessage back;
  const Status s = FromProto(ThroughBytes(proto), CodecLimits(), &back);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(back.kind, summary.kind);
  EXPECT_EQ(back.server_step, summary.server_step);
  EXPECT_EQ(back.separators, summary.separators);
  ASSERT_EQ(back.separator_values.size(), summary.separator_values.size());
  for (size_t i = 0; i < summary.separator_values.size(); ++i) {
    EXPECT_EQ(back.separator_values[i], summary.separator_values[i]);
  }
  ExpectEqual(back.marginal, summary.marginal);
  ASSERT_EQ(back.sparse_priors.size(), summary.sparse_priors.size());
  for (size_t i = 0; i < summary.sparse_priors.size(); ++i) {
    ExpectEqual(back.sparse_priors[i], summary.sparse_priors[i]);
  }
  EXPECT_EQ(back.reloaded, summary.reloaded);
  ExpectEqual(back.reloaded_edges, summary.reloaded_edges);
  EXPECT_EQ(back.CountFloats(), summary.CountFloats());
}

TEST(NetCodecTest, BaselineSummaryWithoutMarginalRoundTrips) {
  SummaryMessage summary = MakeSummary();
  summary.kind = SummaryMessage::Kind::kBaseline;
  summary.marginal = LinearizedMarginal();
  summary.sparse_priors.clear();
  v1::Summary proto;
  ToProto(summary, &proto);
  EXPECT_FALSE(proto.has_marginal());
  SummaryMessage back;
  ASSERT_TRUE(FromProto(ThroughBytes(proto), CodecLimits(), &back).ok());
  EXPECT_EQ(back.kind, SummaryMessage::Kind::kBaseline);
  EXPECT_TRUE(back.marginal.empty());
}

TEST(NetCodecTest, LoopClosureRoundTripsEveryField) {
  const LoopClosurePackage package = MakePackage();
  v1::LoopClosure proto;
  ToProto(package, &proto);
  LoopClosurePackage back;
  const Status s = FromProto(ThroughBytes(proto), CodecLimits(), &back);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_EQ(back.step, package.step);
  ExpectEqual(back.edges, package.edges);
  EXPECT_EQ(back.variables, package.variables);
  ASSERT_EQ(back.values.size(), package.values.size());
  EXPECT_EQ(back.values[0], package.values[0]);
  ExpectEqual(back.prior, package.prior);
  EXPECT_TRUE(back.sparse_priors.empty());
}

// +s: the pieces instead of the prior, and a summary's separator without a value (a
// landmark the device holds and re-triangulates).
TEST(NetCodecTest, SparsifiedLoopClosureAndValuelessSeparatorsRoundTrip) {
  LoopClosurePackage package = MakePackage();
  package.prior = LinearizedMarginal();
  package.sparse_priors = {MakeMarginal({3}, 4.5), MakeMarginal({3}, 5.5)};
  v1::LoopClosure proto;
  ToProto(package, &proto);
  LoopClosurePackage back;
  Status s = FromProto(ThroughBytes(proto), CodecLimits(), &back);
  ASSERT_TRUE(s.ok()) << s.message();
  EXPECT_TRUE(back.prior.empty());
  ASSERT_EQ(back.sparse_priors.size(), 2u);
  ExpectEqual(back.sparse_priors[0], package.sparse_priors[0]);
  ExpectEqual(back.sparse_priors[1], package.sparse_priors[1]);

  SummaryMessage summary = MakeSummary();
  summary.separator_values[2] = Eigen::VectorXd();
  v1::Summary summary_proto;
  ToProto(summary, &summary_proto);
  SummaryMessage summary_back;
  s = FromProto(ThroughBytes(summary_proto), CodecLimits(), &summary_back);
  ASSERT_TRUE(s.ok()) << s.message();
  ASSERT_EQ(summary_back.separator_values.size(), 3u);
  EXPECT_EQ(summary_back.separator_values[1], summary.separator_values[1]);
  EXPECT_EQ(summary_back.separator_values[2].size(), 0);
}

TEST(NetCodecTest, Pose3AndPoint3TypesRoundTrip) {
  LinearizedMarginal m;
  m.keys = {1, 2};
  m.types = {VariableType::kPose3, VariableType::kPoint3};
  m.linearization_point = Numbers(10, 1.0);
  m.information = Symmetric(9, 1.0);
  m.gradient = Numbers(9, 2.0);
  v1::Marginal proto;
  ToProto(m, &proto);
  LinearizedMarginal back;
  const Status s = FromProto(ThroughBytes(proto), CodecLimits(), "m", &back);
  ASSERT_TRUE(s.ok()) << s.message();
  ExpectEqual(back, m);
}

// The summary's dense upper triangle costs 8 bytes a float plus a few bytes of tags:
// the encoding stays within a small factor of the paper's float count.
TEST(NetCodecTest, SummaryBytesAreAboutEightPerFloat) {
  SummaryMessage s = MakeSummary();
  std::vector<Key> keys;
  for (Key k = 0; k < 100; ++k) keys.push_back(k);
  s.separators = keys;
  s.separator_values.assign(keys.size(), Numbers(3, 0.0));
  s.marginal = MakeMarginal(keys, 0.0);
  s.sparse_priors.clear();
  s.reloaded.clear();
  s.reloaded_edges.clear();
  v1::Summary proto;
  ToProto(s, &proto);
  const double bytes = static_cast<double>(proto.ByteSizeLong());
  const double floats = static_cast<double>(s.CountFloats());
  EXPECT_GT(bytes, 8.0 * floats);
  EXPECT_LT(bytes, 8.0 * floats * 1.05);
}

Status DecodeStep(const v1::Step& proto) {
  StepMessage out;
  return FromProto(proto, CodecLimits(), &out);
}
Status DecodeSummary(const v1::Summary& proto) {
  SummaryMessage out;
  return FromProto(proto, CodecLimits(), &out);
}
Status DecodePackage(const v1::LoopClosure& proto) {
  LoopClosurePackage out;
  return FromProto(proto, CodecLimits(), &out);
}

v1::Step StepProto() {
  v1::Step proto;
  ToProto(MakeStep(), &proto);
  return proto;
}
v1::Summary SummaryProto() {
  v1::Summary proto;
  ToProto(MakeSummary(), &proto);
  return proto;
}
v1::LoopClosure PackageProto() {
  v1::LoopClosure proto;
  ToProto(MakePackage(), &proto);
  return proto;
}

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

TEST(NetCodecTest, MalformedStepFieldsAreRefusedByName) {
  v1::Step p = StepProto();
  p.set_step(-3);
  EXPECT_THAT(DecodeStep(p).message(), HasSubstr("step -3.step: negative"));

  p = StepProto();
  p.mutable_edges(1)->set_type(7);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("step 7.edges[1] (edge 2).type: variable type 7"));

  p = StepProto();
  p.mutable_edges(0)->set_measurement(2, kNaN);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("edges[0] (edge 1).measurement[2]: not a finite number"));

  p = StepProto();
  p.mutable_edges(2)->mutable_information_upper()->RemoveLast();
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("edges[2] (edge 3).information_upper: 5 numbers, expected 6"));

  p = StepProto();
  p.mutable_edges(2)->set_information_upper(4, kInf);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("information_upper[4]: not a finite number"));

  p = StepProto();
  p.mutable_edges(0)->set_information_dim(1000);
  EXPECT_THAT(DecodeStep(p).message(), HasSubstr("information_dim: 1000, at most 64"));

  p = StepProto();
  for (int i = 0; i < 70; ++i) p.mutable_edges(0)->add_measurement(1.0);
  EXPECT_THAT(DecodeStep(p).message(), HasSubstr("measurement: 73 numbers, at most 64"));

  p = StepProto();
  p.mutable_edges(3)->set_kind(3);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("edges[3] (edge 4).kind: 3 is not an edge kind"));

  p = StepProto();
  p.mutable_edges(3)->set_sensor_offset(6, kNaN);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("edges[3] (edge 4).sensor_offset[6]: not a finite number"));

  p = StepProto();
  for (int i = 0; i < 70; ++i) p.mutable_edges(3)->add_intrinsics(1.0);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("edges[3] (edge 4).intrinsics: 74 numbers, at most 64"));

  p = StepProto();
  p.mutable_file_values()->add_data(1.0);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("file_values.data: 7 numbers, the sizes add up to 6"));

  p = StepProto();
  p.mutable_file_values()->set_sizes(0, 100);
  EXPECT_THAT(DecodeStep(p).message(), HasSubstr("file_values.sizes[0]: 100, at most 64"));

  p = StepProto();
  p.mutable_file_values()->set_data(1, kNaN);
  EXPECT_THAT(DecodeStep(p).message(), HasSubstr("file_values.data[1]: not a finite"));

  p = StepProto();
  p.add_new_poses(72);
  EXPECT_THAT(DecodeStep(p).message(), HasSubstr("3 new poses but 2 file values"));

  p = StepProto();
  p.add_new_landmarks(5001);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("2 new landmarks but 1 landmark file values"));

  p = StepProto();
  p.mutable_landmark_file_values()->set_data(0, kNaN);
  EXPECT_THAT(DecodeStep(p).message(),
              HasSubstr("landmark_file_values.data[0]: not a finite number"));

  p = StepProto();
  CodecLimits tight;
  tight.max_items = 5;
  StepMessage out;
  EXPECT_THAT(FromProto(p, tight, &out).message(),
              HasSubstr("step 7.held: 6 entries, at most 5"));
}

TEST(NetCodecTest, MalformedSummaryFieldsAreRefusedByName) {
  v1::Summary p = SummaryProto();
  p.set_kind(5);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr("summary of server step 12.kind: 5 is not a summary kind"));

  p = SummaryProto();
  p.set_server_step(-9);
  EXPECT_THAT(DecodeSummary(p).message(), HasSubstr("server_step: below -1"));

  p = SummaryProto();
  p.add_separators(99);
  EXPECT_THAT(DecodeSummary(p).message(), HasSubstr("4 separators but 3 separator values"));

  p = SummaryProto();
  p.mutable_separator_values()->set_data(0, kInf);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr("separator_values.data[0]: not a finite number"));

  p = SummaryProto();
  p.mutable_marginal()->add_types(0);
  EXPECT_THAT(DecodeSummary(p).message(), HasSubstr(".marginal: 2 keys but 3 types"));

  p = SummaryProto();
  p.mutable_marginal()->set_types(1, -1);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.types[1]: variable type -1"));

  p = SummaryProto();
  p.mutable_marginal()->set_dimension(5);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.dimension: 5, its variables' tangent spaces add up to 6"));

  p = SummaryProto();
  p.mutable_marginal()->set_dimension(100000);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.dimension: 100000, at most 4096"));

  p = SummaryProto();
  p.mutable_marginal()->add_linearization_point(0.0);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.linearization_point: 7 numbers, its variables need 6"));

  p = SummaryProto();
  p.mutable_marginal()->set_linearization_point(0, kNaN);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.linearization_point[0]: not a finite number"));

  p = SummaryProto();
  p.mutable_marginal()->mutable_gradient()->RemoveLast();
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.gradient: 5 numbers, expected 6"));

  p = SummaryProto();
  p.mutable_marginal()->set_gradient(3, kNaN);
  EXPECT_THAT(DecodeSummary(p).message(), HasSubstr(".marginal.gradient[3]: not a finite"));

  p = SummaryProto();
  p.mutable_marginal()->add_information_upper(1.0);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".marginal.information_upper: 22 numbers, expected 21"));

  p = SummaryProto();
  p.mutable_sparse_priors(1)->set_information_upper(0, kNaN);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".sparse_priors[1].information_upper[0]: not a finite number"));

  p = SummaryProto();
  p.mutable_reloaded_edges(0)->set_type(9);
  EXPECT_THAT(DecodeSummary(p).message(),
              HasSubstr(".reloaded_edges[0] (edge 9).type: variable type 9"));

  p = SummaryProto();
  CodecLimits tight;
  tight.max_items = 1;
  SummaryMessage out;
  EXPECT_THAT(FromProto(p, tight, &out).message(),
              HasSubstr("separators: 3 entries, at most 1"));
}

TEST(NetCodecTest, MalformedLoopClosureFieldsAreRefusedByName) {
  v1::LoopClosure p = PackageProto();
  p.set_step(-1);
  EXPECT_THAT(DecodePackage(p).message(),
              HasSubstr("loop-closure package of step -1.step: negative"));

  p = PackageProto();
  p.add_variables(4);
  EXPECT_THAT(DecodePackage(p).message(), HasSubstr("2 variables but 1 values"));

  p = PackageProto();
  p.mutable_values()->set_data(2, kNaN);
  EXPECT_THAT(DecodePackage(p).message(), HasSubstr(".values.data[2]: not a finite"));

  p = PackageProto();
  p.mutable_edges(0)->set_measurement(0, kInf);
  EXPECT_THAT(DecodePackage(p).message(),
              HasSubstr(".edges[0] (edge 11).measurement[0]: not a finite"));

  p = PackageProto();
  p.mutable_prior()->mutable_keys()->Clear();
  EXPECT_THAT(DecodePackage(p).message(), HasSubstr(".prior: 0 keys but 1 types"));
}

TEST(NetCodecTest, GarbageBytesDoNotParseOrDecodeQuietly) {
  // Random bytes either fail to parse or decode to a checked message; never a crash.
  std::string bytes;
  for (int i = 0; i < 4096; ++i) bytes.push_back(static_cast<char>((i * 7919) % 251));
  v1::Summary proto;
  if (proto.ParseFromString(bytes)) {
    SummaryMessage out;
    (void)FromProto(proto, CodecLimits(), &out);
  }
  SUCCEED();
}

}  // namespace
}  // namespace csslam
