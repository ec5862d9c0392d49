#include "datasets/vio_generator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <glog/logging.h>
#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_graph.h"
#include "estimator/batch_solver.h"

namespace csslam {
namespace {

// Everything below recomputes geometry and errors with plain Eigen, independently of
// the generator's and the library's pose algebra.

Eigen::Quaterniond Rotation(const Eigen::VectorXd& pose) {
  return Eigen::Quaterniond(pose[6], pose[3], pose[4], pose[5]);
}

struct Camera {
  Eigen::Vector3d center;
  Eigen::Quaterniond rotation;  // camera -> world
};

Camera CameraOf(const Eigen::VectorXd& body, const Eigen::VectorXd& offset) {
  return {body.head<3>() + Rotation(body) * offset.head<3>(),
          Rotation(body) * Rotation(offset)};
}

Eigen::Vector3d InCamera(const Camera& camera, const Eigen::Vector3d& world) {
  return camera.rotation.conjugate() * (world - camera.center);
}

double Cross2(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Proper or touching intersection of segments pq and ab.
bool Crosses(const Eigen::Vector2d& p, const Eigen::Vector2d& q, const VioWall& wall) {
  const double d1 = Cross2(q - p, wall.a - p), d2 = Cross2(q - p, wall.b - p);
  const double d3 = Cross2(wall.b - wall.a, p - wall.a),
               d4 = Cross2(wall.b - wall.a, q - wall.a);
  return d1 * d2 <= 0.0 && d3 * d4 <= 0.0 && !(d1 == 0.0 && d2 == 0.0);
}

double DistanceToSegment(const Eigen::Vector2d& p, const VioWall& wall) {
  const Eigen::Vector2d ab = wall.b - wall.a;
  const double t = std::clamp((p - wall.a).dot(ab) / ab.squaredNorm(), 0.0, 1.0);
  return (wall.a + t * ab - p).norm();
}

// The error of docs/concepts.md for EDGE_SE3:QUAT, and the observation errors.
Eigen::VectorXd Error(const Edge& edge, const PoseGraph& graph) {
  const Eigen::VectorXd& xi = graph.vertices.at(edge.from).value;
  const Eigen::VectorXd& xj = graph.vertices.at(edge.to).value;
  const Eigen::VectorXd& z = edge.measurement;
  if (edge.kind == EdgeKind::kRelativePose) {
    Eigen::VectorXd e(6);
    e.head<3>() = Rotation(xi).conjugate() * (xj.head<3>() - xi.head<3>()) - z.head<3>();
    e.tail<3>() =
        2.0 * (Rotation(z) * (Rotation(xi).conjugate() * Rotation(xj)).conjugate()).vec();
    return e;
  }
  const Eigen::Vector3d p = InCamera(CameraOf(xi, edge.sensor_offset), xj.head<3>());
  if (edge.kind == EdgeKind::kPosePoint) return p - z;
  const Eigen::VectorXd& k = edge.intrinsics;
  return Eigen::Vector2d(k[0] * p.x() / p.z() + k[2], k[1] * p.y() / p.z() + k[3]) - z;
}

// Sample mean and covariance of the whitened errors U e (UᵀU = Ω) of one edge kind:
// for a noise model that matches its information they are 0 and I.
struct Whitened {
  int count = 0;
  Eigen::VectorXd mean;
  Eigen::MatrixXd covariance;
  double mean_chi2 = 0.0;
};

Whitened WhitenedErrors(const PoseGraph& truth, EdgeKind kind) {
  std::vector<Eigen::VectorXd> samples;
  for (const Edge& edge : truth.edges) {
    if (edge.kind != kind) continue;
    const Eigen::MatrixXd u = edge.information.llt().matrixU();
    samples.push_back(u * Error(edge, truth));
  }
  Whitened w;
  w.count = static_cast<int>(samples.size());
  CHECK_GT(w.count, 1);
  const int n = static_cast<int>(samples[0].size());
  w.mean = Eigen::VectorXd::Zero(n);
  for (const auto& s : samples) {
    w.mean += s;
    w.mean_chi2 += s.squaredNorm();
  }
  w.mean /= w.count;
  w.mean_chi2 /= w.count;
  w.covariance = Eigen::MatrixXd::Zero(n, n);
  for (const auto& s : samples) w.covariance += (s - w.mean) * (s - w.mean).transpose();
  w.covariance /= (w.count - 1);
  return w;
}

void ExpectMatchesInformation(const Whitened& w, double tolerance) {
  const int n = static_cast<int>(w.mean.size());
  EXPECT_NEAR(w.mean_chi2 / n, 1.0, tolerance) << "over " << w.count << " edges";
  for (int r = 0; r < n; ++r) {
    EXPECT_NEAR(w.mean[r], 0.0, tolerance) << r;
    for (int c = 0; c < n; ++c) {
      EXPECT_NEAR(w.covariance(r, c), r == c ? 1.0 : 0.0, tolerance)
          << "(" << r << ", " << c << ") of\n" << w.covariance;
    }
  }
}

bool IsObservation(const Edge& edge) { return edge.kind != EdgeKind::kRelativePose; }

// The default data sets, generated once.
struct DataSet {
  VioOptions options;
  PoseGraph noisy, truth;
  std::vector<VioWall> walls;
  double seconds = 0.0;
};

const DataSet& Default(VioOptions::Observation observation) {
  static std::map<VioOptions::Observation, DataSet> sets;
  auto found = sets.find(observation);
  if (found != sets.end()) return found->second;
  DataSet& set = sets[observation];
  set.options.observation = observation;
  const auto start = std::chrono::steady_clock::now();
  const Status status = GenerateVio(set.options, &set.noisy, &set.truth);
  set.seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  CHECK(status.ok()) << status.message();
  CHECK(VioFloorPlan(set.options, &set.walls).ok());
  return set;
}

const DataSet& DefaultPoints() { return Default(VioOptions::Observation::kPoint); }
const DataSet& DefaultPixels() { return Default(VioOptions::Observation::kPixel); }

TEST(VioGeneratorTest, DefaultDataSetHasTheRequestedSize) {
  const DataSet& set = DefaultPoints();
  const PoseGraph& graph = set.noisy;
  const int k = set.options.num_keyframes;
  std::cout << "default VIO set generated in " << set.seconds << " s\n";
  EXPECT_EQ(graph.NumPoses(), 3000);
  EXPECT_GE(graph.NumLandmarks(), 15000);
  EXPECT_LE(graph.NumLandmarks(), 40000);
  std::vector<int> per_keyframe(k, 0);
  std::map<Key, int> per_landmark;
  int odometry = 0;
  for (const Edge& edge : graph.edges) {
    if (IsObservation(edge)) {
      EXPECT_EQ(edge.kind, EdgeKind::kPosePoint);
      ++per_keyframe[edge.from];
      ++per_landmark[edge.to];
    } else {
      ++odometry;
    }
  }
  EXPECT_EQ(odometry, k - 1);
  EXPECT_EQ(static_cast<int>(per_landmark.size()), graph.NumLandmarks());
  for (int i = 0; i < k; ++i) {
    EXPECT_GE(per_keyframe[i], 15) << "keyframe " << i;
    EXPECT_LE(per_keyframe[i], set.options.max_observations_per_keyframe);
  }
  for (const auto& [landmark, count] : per_landmark) EXPECT_GE(count, 2) << landmark;
}

// Ids, kinds and the order of vertices and edges, for both observation kinds.
void ExpectWellFormed(const DataSet& set) {
  const PoseGraph& graph = set.noisy;
  const int k = set.options.num_keyframes;
  const bool pixel = set.options.observation == VioOptions::Observation::kPixel;
  Key expected = 0;
  for (const auto& [key, vertex] : graph.vertices) {
    ASSERT_EQ(key, expected++);
    EXPECT_EQ(vertex.type, key < k ? VariableType::kPose3 : VariableType::kPoint3);
    EXPECT_TRUE(vertex.value.allFinite());
    if (key < k) {
      EXPECT_NEAR(vertex.value.tail<4>().norm(), 1.0, 1e-12);
    }
  }
  ASSERT_EQ(set.truth.vertices.size(), graph.vertices.size());
  ASSERT_EQ(set.truth.edges.size(), graph.edges.size());
  EXPECT_TRUE(graph.fixed.empty());

  const Eigen::VectorXd offset = VioCameraOffset(set.options);
  // The offset maps body x (forward) to the camera's optical axis z.
  EXPECT_TRUE((Rotation(offset) * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitX()));
  EXPECT_TRUE((Rotation(offset) * Eigen::Vector3d::UnitY()).isApprox(-Eigen::Vector3d::UnitZ()));
  Key next_landmark = k;  // landmarks are numbered in order of first observation
  Key last_from = 0, last_to = -1;
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    const Edge& edge = graph.edges[e];
    EXPECT_EQ(edge.id, static_cast<std::int64_t>(e));
    EXPECT_EQ(edge.type, VariableType::kPose3);
    ASSERT_EQ(edge.measurement.size(), MeasurementSize(edge));
    ASSERT_EQ(edge.information.rows(), ErrorSize(edge));
    EXPECT_TRUE(edge.information.isApprox(edge.information.transpose()));
    if (!IsObservation(edge)) {
      // The odometry edge into keyframe i opens keyframe i's edges.
      EXPECT_EQ(edge.from, last_from) << e;
      EXPECT_EQ(edge.to, edge.from + 1);
      last_from = edge.to;
      last_to = -1;
      continue;
    }
    EXPECT_EQ(edge.kind, pixel ? EdgeKind::kPixel : EdgeKind::kPosePoint);
    EXPECT_EQ(edge.from, last_from) << e;
    EXPECT_GT(edge.to, last_to) << "observations of a keyframe by ascending landmark id";
    last_to = edge.to;
    ASSERT_GE(edge.to, k);
    EXPECT_LE(edge.to, next_landmark);
    if (edge.to == next_landmark) ++next_landmark;
    EXPECT_EQ(edge.sensor_offset, offset);
    if (pixel) {
      EXPECT_EQ(edge.intrinsics, Eigen::VectorXd(set.options.intrinsics));
    } else {
      EXPECT_EQ(edge.intrinsics.size(), 0);
    }
  }
  EXPECT_EQ(last_from, k - 1);
  EXPECT_EQ(next_landmark, static_cast<Key>(graph.vertices.size()));
}

TEST(VioGeneratorTest, GraphIsWellFormed) {
  ExpectWellFormed(DefaultPoints());
  ExpectWellFormed(DefaultPixels());
}

TEST(VioGeneratorTest, SameSeedSameBytesOtherSeedOtherData) {
  VioOptions options;
  options.num_keyframes = 400;
  for (const auto observation :
       {VioOptions::Observation::kPoint, VioOptions::Observation::kPixel}) {
    options.observation = observation;
    PoseGraph a, a_truth, b, b_truth, c, c_truth;
    options.seed = 5;
    ASSERT_TRUE(GenerateVio(options, &a, &a_truth).ok());
    ASSERT_TRUE(GenerateVio(options, &b, &b_truth).ok());
    options.seed = 6;
    ASSERT_TRUE(GenerateVio(options, &c, &c_truth).ok());
    const std::string text = G2oToString(a);
    EXPECT_EQ(text, G2oToString(b));
    EXPECT_EQ(G2oToString(a_truth), G2oToString(b_truth));
    EXPECT_NE(text, G2oToString(c));
    EXPECT_NE(G2oToString(a_truth), G2oToString(c_truth));
  }
}

TEST(VioGeneratorTest, FloorPlanIsTheRoomGridWithADoorInEveryInnerWall) {
  const DataSet& set = DefaultPoints();
  const VioOptions& o = set.options;
  double length = 0.0;
  for (const VioWall& wall : set.walls) {
    length += (wall.b - wall.a).norm();
    // Every wall lies on the room grid's lines.
    const bool vertical = wall.a.x() == wall.b.x();
    const bool horizontal = wall.a.y() == wall.b.y();
    ASSERT_TRUE(vertical || horizontal);
    const double line = vertical ? wall.a.x() / (o.floor_size_x / o.rooms_x)
                                 : wall.a.y() / (o.floor_size_y / o.rooms_y);
    EXPECT_NEAR(line, std::round(line), 1e-9);
  }
  const int doors = (o.rooms_x - 1) * o.rooms_y + (o.rooms_y - 1) * o.rooms_x;
  const double grid = 2 * (o.floor_size_x + o.floor_size_y) +
                      (o.rooms_x - 1) * o.floor_size_y + (o.rooms_y - 1) * o.floor_size_x;
  EXPECT_NEAR(length, grid - doors * o.door_width, 1e-6);
  EXPECT_EQ(set.walls.size(), static_cast<size_t>(4 + 2 * doors));
}

TEST(VioGeneratorTest, WalkStaysInsideTheFloorAndOutOfTheWalls) {
  const DataSet& set = DefaultPoints();
  const VioOptions& o = set.options;
  const int k = o.num_keyframes;
  std::set<int> rooms;
  for (int i = 0; i < k; ++i) {
    const Eigen::VectorXd& pose = set.truth.vertices.at(i).value;
    const Eigen::Vector2d xy = pose.head<2>();
    ASSERT_GT(xy.x(), 0.0);
    ASSERT_LT(xy.x(), o.floor_size_x);
    ASSERT_GT(xy.y(), 0.0);
    ASSERT_LT(xy.y(), o.floor_size_y);
    for (const VioWall& wall : set.walls) {
      // Half a door's width is the closest it comes (passing a door's jamb; the
      // sampled curve is within a centimetre of the door's centre).
      ASSERT_GE(DistanceToSegment(xy, wall), 0.5 * o.door_width - 0.01) << "keyframe " << i;
    }
    EXPECT_NEAR(pose[2], o.head_height, o.head_bob + 1e-9);
    // Gravity-aligned head: small roll and pitch.
    const Eigen::Vector3d up = Rotation(pose) * Eigen::Vector3d::UnitZ();
    EXPECT_LT(std::acos(std::min(1.0, up.z())), 0.15) << "keyframe " << i;
    rooms.insert(static_cast<int>(xy.x() / (o.floor_size_x / o.rooms_x)) +
                 o.rooms_x * static_cast<int>(xy.y() / (o.floor_size_y / o.rooms_y)));
    if (i == 0) continue;
    const Eigen::VectorXd& previous = set.truth.vertices.at(i - 1).value;
    for (const VioWall& wall : set.walls) {
      ASSERT_FALSE(Crosses(previous.head<2>(), xy, wall)) << "keyframe " << i;
    }
    const double step = (pose.head<3>() - previous.head<3>()).norm();
    EXPECT_GT(step, o.keyframe_spacing * (1 - o.keyframe_spacing_jitter) - 0.05);
    EXPECT_LT(step, o.keyframe_spacing * (1 + o.keyframe_spacing_jitter) + 0.05);
    // Smooth heading: no turning on the spot between keyframes.
    const Eigen::Vector3d forward = Rotation(pose) * Eigen::Vector3d::UnitX();
    const Eigen::Vector3d previous_forward = Rotation(previous) * Eigen::Vector3d::UnitX();
    EXPECT_GT(forward.dot(previous_forward), std::cos(0.8)) << "keyframe " << i;
  }
  EXPECT_EQ(static_cast<int>(rooms.size()), o.rooms_x * o.rooms_y);
}

// Every observation is of a landmark the true camera can see.
void ExpectObservationsVisible(const DataSet& set) {
  const VioOptions& o = set.options;
  const Eigen::VectorXd offset = VioCameraOffset(o);
  for (const Edge& edge : set.truth.edges) {
    if (!IsObservation(edge)) continue;
    const Camera camera = CameraOf(set.truth.vertices.at(edge.from).value, offset);
    const Eigen::Vector3d landmark = set.truth.vertices.at(edge.to).value;
    const Eigen::Vector3d p = InCamera(camera, landmark);
    ASSERT_GE(p.z(), o.min_depth) << edge.id;
    ASSERT_LE(p.norm(), o.max_range) << edge.id;
    const double u = o.intrinsics[0] * p.x() / p.z() + o.intrinsics[2];
    const double v = o.intrinsics[1] * p.y() / p.z() + o.intrinsics[3];
    ASSERT_TRUE(u >= 0 && u < o.image_width && v >= 0 && v < o.image_height) << edge.id;
    ASSERT_GE(landmark.z(), 0.0);
    ASSERT_LE(landmark.z(), o.wall_height);
    for (const VioWall& wall : set.walls) {
      ASSERT_FALSE(Crosses(camera.center.head<2>(), landmark.head<2>(), wall))
          << "edge " << edge.id << " sees through a wall";
    }
  }
}

TEST(VioGeneratorTest, EveryObservationIsVisibleInTheGroundTruth) {
  ExpectObservationsVisible(DefaultPoints());
  ExpectObservationsVisible(DefaultPixels());
}

TEST(VioGeneratorTest, EveryLandmarkIsSeenTwiceOverABaseline) {
  const DataSet& set = DefaultPoints();
  const Eigen::VectorXd offset = VioCameraOffset(set.options);
  std::map<Key, std::vector<Eigen::Vector3d>> centers;
  for (const Edge& edge : set.truth.edges) {
    if (!IsObservation(edge)) continue;
    centers[edge.to].push_back(CameraOf(set.truth.vertices.at(edge.from).value, offset).center);
  }
  for (const auto& [landmark, c] : centers) {
    ASSERT_GE(c.size(), 2u);
    double baseline = 0.0;
    for (const auto& x : c) baseline = std::max(baseline, (x - c.front()).norm());
    EXPECT_GE(baseline, set.options.min_landmark_baseline) << landmark;
  }
}

TEST(VioGeneratorTest, RevisitsReobserveOldLandmarks) {
  const DataSet& set = DefaultPoints();
  std::map<Key, std::pair<Key, Key>> span;  // first and last observing keyframe
  for (const Edge& edge : set.truth.edges) {
    if (!IsObservation(edge)) continue;
    auto [it, inserted] = span.emplace(edge.to, std::make_pair(edge.from, edge.from));
    if (!inserted) it->second.second = edge.from;
  }
  int long_span = 0;
  std::set<Key> closing_keyframes;
  for (const auto& [landmark, s] : span) {
    if (s.second - s.first >= 500) {
      ++long_span;
      closing_keyframes.insert(s.second);
    }
  }
  // Loop closures throughout: many landmarks seen again 500+ keyframes (200+ m of
  // walking) later, from many keyframes.
  EXPECT_GE(long_span, 1000);
  EXPECT_GE(closing_keyframes.size(), 200u);
}

TEST(VioGeneratorTest, NoiseMatchesTheInformationOfEveryEdge) {
  // 2999 odometry edges: tolerance ~4 standard errors of a sample variance.
  ExpectMatchesInformation(WhitenedErrors(DefaultPoints().truth, EdgeKind::kRelativePose),
                           0.1);
  // ~140k observations of each kind.
  ExpectMatchesInformation(WhitenedErrors(DefaultPoints().truth, EdgeKind::kPosePoint),
                           0.02);
  ExpectMatchesInformation(WhitenedErrors(DefaultPixels().truth, EdgeKind::kPixel), 0.02);
}

TEST(VioGeneratorTest, OdometryInformationIsGravityAligned) {
  const DataSet& set = DefaultPoints();
  const VioOptions& o = set.options;
  for (const Edge& edge : set.truth.edges) {
    if (IsObservation(edge)) continue;
    const Eigen::Vector3d up =
        Rotation(set.truth.vertices.at(edge.from).value).conjugate() * Eigen::Vector3d::UnitZ();
    const Eigen::Matrix3d rotation_information = edge.information.bottomRightCorner<3, 3>();
    // Yaw (about the world's up axis) is the least observed direction.
    const double yaw_information = 1.0 / (o.sigma_odometry_yaw * o.sigma_odometry_yaw);
    EXPECT_NEAR(up.dot(rotation_information * up), yaw_information, 1e-9 * yaw_information);
    const Eigen::Vector3d level = up.cross(Eigen::Vector3d::UnitX()).normalized();
    const double tilt_information =
        1.0 / (o.sigma_odometry_roll_pitch * o.sigma_odometry_roll_pitch);
    EXPECT_NEAR(level.dot(rotation_information * level), tilt_information,
                1e-9 * tilt_information);
    EXPECT_TRUE((edge.information.topRightCorner<3, 3>().isZero()));
  }
}

TEST(VioGeneratorTest, NoisyValuesComeFromTheMeasurements) {
  const DataSet& set = DefaultPoints();
  const PoseGraph& noisy = set.noisy;
  EXPECT_EQ(noisy.vertices.at(0).value, set.truth.vertices.at(0).value);
  std::set<Key> seen;
  for (const Edge& edge : noisy.edges) {
    const Eigen::VectorXd& from = noisy.vertices.at(edge.from).value;
    const Eigen::VectorXd& to = noisy.vertices.at(edge.to).value;
    if (!IsObservation(edge)) {
      // Composed odometry: the noisy pair has zero error.
      EXPECT_LT(Error(edge, noisy).norm(), 1e-9) << edge.id;
    } else if (seen.insert(edge.to).second) {
      // A landmark starts at its first observation.
      const Eigen::Vector3d expected =
          CameraOf(from, edge.sensor_offset).center +
          CameraOf(from, edge.sensor_offset).rotation * Eigen::Vector3d(edge.measurement);
      EXPECT_LT((to.head<3>() - expected).norm(), 1e-9) << edge.id;
    }
  }
  // The odometry drifts, but not wildly: metres over ~1.2 km of walking.
  const Key last = set.options.num_keyframes - 1;
  const double drift = (noisy.vertices.at(last).value.head<3>() -
                        set.truth.vertices.at(last).value.head<3>()).norm();
  EXPECT_GT(drift, 0.1);
  EXPECT_LT(drift, 50.0);
}

TEST(VioGeneratorTest, PixelLandmarksStartInFrontOfTheirFirstCamera) {
  const DataSet& set = DefaultPixels();
  const VioOptions& o = set.options;
  std::set<Key> seen;
  int near_truth = 0;
  for (const Edge& edge : set.noisy.edges) {
    if (!IsObservation(edge) || !seen.insert(edge.to).second) continue;
    const Camera camera = CameraOf(set.noisy.vertices.at(edge.from).value, edge.sensor_offset);
    const Eigen::Vector3d p = InCamera(camera, set.noisy.vertices.at(edge.to).value);
    EXPECT_GE(p.norm(), o.min_depth - 1e-9);
    EXPECT_LE(p.norm(), o.max_range + 1e-9);
    EXPECT_GT(p.z(), 0.0);
    // Along the measured ray: reprojects onto the measured pixel.
    EXPECT_LT(Error(edge, set.noisy).norm(), 1e-6) << edge.id;
    // The triangulation in its first camera against the truth in the true camera
    // (the odometry's drift aside).
    const Camera true_camera =
        CameraOf(set.truth.vertices.at(edge.from).value, edge.sensor_offset);
    const Eigen::Vector3d true_p = InCamera(true_camera, set.truth.vertices.at(edge.to).value);
    near_truth += (p - true_p).norm() < 0.25 * true_p.norm() ? 1 : 0;
  }
  // Most triangulations are good guesses, within a quarter of the landmark's distance.
  std::cout << near_truth << " of " << seen.size()
            << " pixel landmarks start within 25% of their distance\n";
  EXPECT_GT(near_truth, static_cast<int>(seen.size()) * 3 / 4);
}

TEST(VioGeneratorTest, RoundTripsThroughG2o) {
  for (const DataSet* set : {&DefaultPoints(), &DefaultPixels()}) {
    const PoseGraph prefix = set->noisy.Prefix(200);
    PoseGraph read;
    const Status status = ReadG2oFromString(G2oToString(prefix), "vio", G2oReadOptions(), &read);
    ASSERT_TRUE(status.ok()) << status.message();
    ASSERT_EQ(read.vertices.size(), prefix.vertices.size());
    ASSERT_EQ(read.edges.size(), prefix.edges.size());
    for (const auto& [key, vertex] : prefix.vertices) {
      EXPECT_EQ(read.vertices.at(key).type, vertex.type);
      EXPECT_TRUE(read.vertices.at(key).value.isApprox(vertex.value, 1e-15)) << key;
    }
    for (size_t e = 0; e < prefix.edges.size(); ++e) {
      const Edge& a = prefix.edges[e];
      const Edge& b = read.edges[e];
      EXPECT_EQ(b.kind, a.kind);
      EXPECT_EQ(b.from, a.from);
      EXPECT_EQ(b.to, a.to);
      // Quaternions are normalized again on reading: equal to the last bits.
      EXPECT_TRUE(b.measurement.isApprox(a.measurement, 1e-15));
      EXPECT_TRUE(b.information.isApprox(a.information, 1e-12));
      if (IsObservation(a)) {
        EXPECT_EQ(b.sensor_offset, a.sensor_offset);
      }
      if (a.kind == EdgeKind::kPixel) {
        EXPECT_EQ(b.intrinsics, a.intrinsics);
      }
    }
  }
}

// End to end with the library's factors: the batch optimum of a consistent data set
// has cost ½ χ² with χ² ≈ (residuals − free parameters), and it undoes the drift.
TEST(VioGeneratorTest, BatchOptimumMatchesTheNoiseLevel) {
  VioOptions options;
  options.num_keyframes = 400;
  PoseGraph noisy, truth, solution;
  ASSERT_TRUE(GenerateVio(options, &noisy, &truth).ok());
  const BatchSolverSummary summary = SolvePoseGraph(noisy, BatchSolverOptions(), &solution);
  ASSERT_TRUE(summary.usable) << summary.termination;
  int residuals = 0;
  for (const Edge& edge : noisy.edges) residuals += ErrorSize(edge);
  const int parameters = 6 * (noisy.NumPoses() - 1) + 3 * noisy.NumLandmarks();
  const double expected = 0.5 * (residuals - parameters);
  // The relative spread of a χ² with ~10^4 degrees of freedom is about 1%.
  EXPECT_NEAR(summary.final_cost / expected, 1.0, 0.04)
      << summary.final_cost << " vs " << expected;
  double odometry = 0.0, optimized = 0.0;
  for (Key k = 0; k < options.num_keyframes; ++k) {
    const Eigen::Vector3d t = truth.vertices.at(k).value.head<3>();
    odometry += (noisy.vertices.at(k).value.head<3>() - t).squaredNorm();
    optimized += (solution.vertices.at(k).value.head<3>() - t).squaredNorm();
  }
  EXPECT_LT(optimized, 0.04 * odometry);  // RMSE at most a fifth of the odometry's
}

// Plain-Eigen composition a ∘ b of [x y z qx qy qz qw] poses, and a point moved by a.
Eigen::VectorXd Composed(const Eigen::VectorXd& a, const Eigen::VectorXd& b) {
  Eigen::VectorXd c(7);
  c.head<3>() = a.head<3>() + Rotation(a) * b.head<3>();
  c.tail<4>() = (Rotation(a) * Rotation(b)).coeffs();
  return c;
}

struct Walkers {
  VioOptions options;
  VioWalkersOptions walkers;
  MultiDeviceGraph noisy, truth;
  std::vector<Eigen::VectorXd> starts;
};

const Walkers& FourWalkers() {
  static Walkers* set = [] {
    auto* w = new Walkers;
    w->options.max_observations_per_keyframe = 20;
    w->walkers.walkers = 4;
    const Status status = GenerateVioWalkers(w->options, w->walkers, &w->noisy, &w->truth,
                                             &w->starts);
    CHECK(status.ok()) << status.message();
    return w;
  }();
  return *set;
}

// Walker 0 is the single walk of the same options, moved into its own frame; every
// device starts at the identity, each in its own room.
TEST(VioGeneratorTest, WalkersShareTheFloorEachInItsOwnFrame) {
  const Walkers& set = FourWalkers();
  ASSERT_EQ(set.noisy.devices.size(), 4u);
  ASSERT_EQ(set.starts.size(), 4u);
  PoseGraph single, single_truth;
  ASSERT_TRUE(GenerateVio(set.options, &single, &single_truth).ok());
  const PoseGraph& zero = set.noisy.devices[0];
  ASSERT_EQ(zero.edges.size(), single.edges.size());
  for (size_t e = 0; e < single.edges.size(); ++e) {
    EXPECT_EQ(zero.edges[e].from, single.edges[e].from);
    EXPECT_EQ(zero.edges[e].to, single.edges[e].to);
    EXPECT_EQ(zero.edges[e].measurement, single.edges[e].measurement) << e;
    EXPECT_EQ(zero.edges[e].information, single.edges[e].information) << e;
  }
  ASSERT_EQ(zero.vertices.size(), single.vertices.size());
  const Eigen::VectorXd& start = set.starts[0];
  EXPECT_LT((single_truth.vertices.at(0).value - start).norm(), 1e-15);
  for (const auto& [key, vertex] : zero.vertices) {
    const Eigen::VectorXd& world = single.vertices.at(key).value;
    if (IsPose(vertex.type)) {
      EXPECT_LT((Composed(start, vertex.value).head<3>() - world.head<3>()).norm(), 1e-9) << key;
      EXPECT_LT(Rotation(Composed(start, vertex.value)).angularDistance(Rotation(world)), 1e-9);
    } else {
      EXPECT_LT((start.head<3>() + Rotation(start) * vertex.value - world).norm(), 1e-9) << key;
    }
  }
  std::set<std::pair<int, int>> rooms;
  const double room_x = set.options.floor_size_x / set.options.rooms_x;
  const double room_y = set.options.floor_size_y / set.options.rooms_y;
  for (int d = 0; d < 4; ++d) {
    for (const MultiDeviceGraph* graph : {&set.noisy, &set.truth}) {
      const Eigen::VectorXd& first = graph->devices[d].vertices.at(0).value;
      EXPECT_LT(first.head<3>().norm(), 1e-12) << d;
      EXPECT_LT(Rotation(first).angularDistance(Eigen::Quaterniond::Identity()), 1e-12) << d;
    }
    rooms.emplace(static_cast<int>(set.starts[d][0] / room_x),
                  static_cast<int>(set.starts[d][1] / room_y));
    EXPECT_EQ(set.noisy.devices[d].NumPoses(), set.options.num_keyframes);
    EXPECT_GT(set.noisy.devices[d].NumLandmarks(), 1000) << d;
  }
  EXPECT_EQ(rooms.size(), 4u);
}

// Every place edge ties two walkers' true poses on the floor that are near and look the
// same way, and its noise is the Gaussian its information states.
TEST(VioGeneratorTest, PlaceEdgesTieNearbyKeyframesWithTheirStatedNoise) {
  const Walkers& set = FourWalkers();
  PoseGraph world;  // every walker's true keyframes on the floor, keys 100000·d + i
  for (int d = 0; d < 4; ++d) {
    for (const auto& [key, vertex] : set.truth.devices[d].vertices) {
      if (IsPose(vertex.type)) {
        world.vertices[100000 * d + key] = Vertex{vertex.type, Composed(set.starts[d], vertex.value)};
      }
    }
  }
  std::set<std::pair<int, int>> pairs;
  for (const InterDeviceEdge& inter : set.noisy.inter_device) {
    EXPECT_LT(inter.from.device, inter.to.device);
    pairs.emplace(inter.from.device, inter.to.device);
    Edge edge = inter.edge;
    edge.from = 100000 * inter.from.device + inter.from.key;
    edge.to = 100000 * inter.to.device + inter.to.key;
    const Eigen::VectorXd& a = world.vertices.at(edge.from).value;
    const Eigen::VectorXd& b = world.vertices.at(edge.to).value;
    EXPECT_LE((a.head<3>() - b.head<3>()).norm(), set.walkers.place_radius);
    EXPECT_LE(std::acos(std::clamp((Rotation(a) * Eigen::Vector3d::UnitX())
                                       .dot(Rotation(b) * Eigen::Vector3d::UnitX()),
                                   -1.0, 1.0)),
              set.walkers.place_max_angle_rad + 1e-12);
    world.edges.push_back(edge);
  }
  EXPECT_EQ(pairs.size(), 6u) << "every pair of the four walkers meets";
  ASSERT_GE(world.edges.size(), 100u);
  ExpectMatchesInformation(WhitenedErrors(world, EdgeKind::kRelativePose), 0.35);
  EXPECT_EQ(set.truth.inter_device.size(), set.noisy.inter_device.size());
}

TEST(VioGeneratorTest, RejectsWalkerOptionsOutOfRange) {
  MultiDeviceGraph graph;
  VioWalkersOptions w;
  w.walkers = 0;
  Status status = GenerateVioWalkers(VioOptions(), w, &graph);
  EXPECT_NE(status.message().find("walkers"), std::string::npos) << status.message();
  w = VioWalkersOptions();
  w.sigma_place_rotation = -1.0;
  status = GenerateVioWalkers(VioOptions(), w, &graph);
  EXPECT_NE(status.message().find("sigma"), std::string::npos) << status.message();
  EXPECT_TRUE(graph.devices.empty());
}

TEST(VioGeneratorTest, RejectsOptionsOutOfRange) {
  PoseGraph graph;
  auto fails = [&](VioOptions options, const std::string& mention) {
    const Status status = GenerateVio(options, &graph);
    EXPECT_FALSE(status.ok()) << mention;
    EXPECT_NE(status.message().find(mention), std::string::npos) << status.message();
  };
  VioOptions o;
  o.num_keyframes = 1;
  fails(o, "num_keyframes");
  o = VioOptions();
  o.rooms_x = 20;  // 2.5 m rooms cannot hold a door and the walker's clearance
  fails(o, "rooms too small");
  o = VioOptions();
  o.sigma_pixel = 0.0;
  fails(o, "sigma");
  o = VioOptions();
  o.min_depth = 9.0;
  fails(o, "min_depth");
  EXPECT_TRUE(graph.vertices.empty());
}

}  // namespace
}  // namespace csslam
