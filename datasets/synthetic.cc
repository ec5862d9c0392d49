#include "datasets/synthetic.h"

#include <array>
#include <cmath>
#include <cstdint>
#include <random>
#include <unordered_map>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <glog/logging.h>

#include "datasets/pose_ops.h"
#include "datasets/seeded_random.h"

namespace csslam {
namespace {

using Random = SeededRandom;

struct NoiseModel {
  double sigma_translation;
  double sigma_rotation;
  double loop_closure_probability;
  int max_loop_closures_per_pose;
};

// A true trajectory: poses in time order and the lattice cell of each (same cell
// means same position, which is where loop closures are found).
struct Trajectory {
  std::vector<Eigen::VectorXd> poses;
  std::vector<std::int64_t> cells;
};

void CheckNoiseModel(const NoiseModel& noise) {
  CHECK_GT(noise.sigma_translation, 0.0);
  CHECK_GT(noise.sigma_rotation, 0.0);
  CHECK_GE(noise.loop_closure_probability, 0.0);
  CHECK_LE(noise.loop_closure_probability, 1.0);
  CHECK_GE(noise.max_loop_closures_per_pose, 0);
}

// A small random pose n, measurements being Between(true) ⊕ n. Always draws the
// same number of Gaussians so the noise stream stays aligned whatever the sigmas.
Eigen::VectorXd NoisePose(VariableType type, const NoiseModel& noise,
                          Random* random) {
  if (type == VariableType::kPose2) {
    Eigen::VectorXd n(3);
    n[0] = noise.sigma_translation * random->Gaussian();
    n[1] = noise.sigma_translation * random->Gaussian();
    n[2] = noise.sigma_rotation * random->Gaussian();
    return n;
  }
  Eigen::Vector3d translation, rotation_vector;
  for (int k = 0; k < 3; ++k) {
    translation[k] = noise.sigma_translation * random->Gaussian();
  }
  for (int k = 0; k < 3; ++k) {
    rotation_vector[k] = noise.sigma_rotation * random->Gaussian();
  }
  const double angle = rotation_vector.norm();
  const Eigen::Quaterniond q =
      angle > 0.0 ? Eigen::Quaterniond(
                        Eigen::AngleAxisd(angle, rotation_vector / angle))
                  : Eigen::Quaterniond::Identity();
  Eigen::VectorXd n(7);
  n.head<3>() = translation;
  n.tail<4>() = q.normalized().coeffs();
  return n;
}

Eigen::MatrixXd Information(VariableType type, const NoiseModel& noise) {
  const int translation_size = type == VariableType::kPose2 ? 2 : 3;
  const int size = TangentSize(type);
  Eigen::VectorXd diagonal(size);
  // (1/sigma)² rather than 1/sigma²: round sigmas such as 0.05 then give round
  // informations (400, not 399.99999999999994) in the written files.
  const double inverse_translation = 1.0 / noise.sigma_translation;
  const double inverse_rotation = 1.0 / noise.sigma_rotation;
  diagonal.head(translation_size)
      .setConstant(inverse_translation * inverse_translation);
  diagonal.tail(size - translation_size)
      .setConstant(inverse_rotation * inverse_rotation);
  return diagonal.asDiagonal();
}

// Turns a true trajectory into the noisy graph (vertices composed from the noisy
// odometry) and, optionally, the ground-truth graph (same edges, true vertices).
PoseGraph BuildGraph(VariableType type, const Trajectory& trajectory,
                     const NoiseModel& noise, std::uint64_t* seed_state,
                     PoseGraph* ground_truth) {
  CheckNoiseModel(noise);
  Random loop_random(SplitMix64(seed_state));
  Random noise_random(SplitMix64(seed_state));
  const Eigen::MatrixXd information = Information(type, noise);
  const auto& truth = trajectory.poses;
  const int n = static_cast<int>(truth.size());

  PoseGraph graph;
  auto add_edge = [&](int from, int to) {
    Edge edge;
    edge.id = static_cast<std::int64_t>(graph.edges.size());
    edge.from = from;
    edge.to = to;
    edge.type = type;
    edge.measurement =
        ComposePoses(type, BetweenPoses(type, truth[from], truth[to]),
                     NoisePose(type, noise, &noise_random));
    edge.information = information;
    graph.edges.push_back(std::move(edge));
  };

  // Earlier visits of each cell, oldest first.
  std::unordered_map<std::int64_t, std::vector<int>> visits;
  Eigen::VectorXd noisy_pose = IdentityPose(type);
  for (int i = 0; i < n; ++i) {
    if (i > 0) {
      add_edge(i - 1, i);
      noisy_pose = ComposePoses(type, noisy_pose, graph.edges.back().measurement);
      int closures = 0;
      for (int j : visits[trajectory.cells[i]]) {
        if (closures >= noise.max_loop_closures_per_pose) break;
        if (j >= i - 1) continue;  // the odometry edge already links i-1 and i
        if (loop_random.Bernoulli(noise.loop_closure_probability)) {
          add_edge(j, i);
          ++closures;
        }
      }
    }
    visits[trajectory.cells[i]].push_back(i);
    graph.vertices[i] = Vertex{type, noisy_pose};
  }

  if (ground_truth != nullptr) {
    *ground_truth = PoseGraph();
    for (int i = 0; i < n; ++i) ground_truth->vertices[i] = Vertex{type, truth[i]};
    ground_truth->edges = graph.edges;
  }
  return graph;
}

// The four grid headings, counter-clockwise from +x; angles already in the
// [-pi, pi) range WrapAngle produces, so that true poses are exact.
constexpr std::array<int, 4> kHeadingDx = {1, 0, -1, 0};
constexpr std::array<int, 4> kHeadingDy = {0, 1, 0, -1};
constexpr std::array<double, 4> kHeadingAngle = {0.0, M_PI / 2, -M_PI, -M_PI / 2};

Trajectory ManhattanTrajectory(const ManhattanOptions& options,
                               std::uint64_t* seed_state) {
  CHECK_GE(options.poses, 1);
  CHECK_GE(options.grid_size, 2) << "a 1-cell grid leaves nowhere to move";
  CHECK_GT(options.step_length, 0.0);
  Random random(SplitMix64(seed_state));
  const int size = options.grid_size;
  auto inside = [size](int x, int y) {
    return x >= 0 && x < size && y >= 0 && y < size;
  };

  Trajectory trajectory;
  int x = 0, y = 0, heading = 0;
  for (int i = 0; i < options.poses; ++i) {
    if (i > 0) {
      if (random.Bernoulli(options.turn_probability)) {
        heading = (heading + (random.Coin() ? 1 : 3)) % 4;
      }
      if (!inside(x + kHeadingDx[heading], y + kHeadingDy[heading])) {
        // At a border: turn to a side that stays inside (one always does on a grid
        // of at least 2 x 2), at random if both do.
        const int left = (heading + 1) % 4, right = (heading + 3) % 4;
        const bool left_ok = inside(x + kHeadingDx[left], y + kHeadingDy[left]);
        const bool right_ok = inside(x + kHeadingDx[right], y + kHeadingDy[right]);
        if (left_ok && right_ok) {
          heading = random.Coin() ? left : right;
        } else if (left_ok || right_ok) {
          heading = left_ok ? left : right;
        } else {
          heading = (heading + 2) % 4;
        }
      }
      x += kHeadingDx[heading];
      y += kHeadingDy[heading];
    }
    Eigen::VectorXd pose(3);
    pose << options.step_length * x, options.step_length * y,
        kHeadingAngle[heading];
    trajectory.poses.push_back(pose);
    trajectory.cells.push_back(static_cast<std::int64_t>(y) * size + x);
  }
  return trajectory;
}

// The serpentine (boustrophedon) order over a size³ lattice: x fastest, then y,
// then z, each axis reversing after each pass of the next-slower one, so that
// consecutive cells are adjacent.
std::vector<Eigen::Vector3i> SerpentineCells(int size) {
  std::vector<Eigen::Vector3i> cells;
  cells.reserve(static_cast<size_t>(size) * size * size);
  int row = 0;
  for (int z = 0; z < size; ++z) {
    for (int yi = 0; yi < size; ++yi, ++row) {
      const int y = z % 2 == 0 ? yi : size - 1 - yi;
      for (int xi = 0; xi < size; ++xi) {
        const int x = row % 2 == 0 ? xi : size - 1 - xi;
        cells.emplace_back(x, y, z);
      }
    }
  }
  return cells;
}

Eigen::Vector4d YawQuaternion(int heading) {
  // Exact values for multiples of pi/2 (coefficients x, y, z, w).
  const double s = std::sqrt(0.5);
  static const std::array<Eigen::Vector4d, 4> kQuaternions = {
      Eigen::Vector4d(0, 0, 0, 1), Eigen::Vector4d(0, 0, s, s),
      Eigen::Vector4d(0, 0, 1, 0), Eigen::Vector4d(0, 0, -s, s)};
  return kQuaternions[heading];
}

Trajectory Grid3dTrajectory(const Grid3dOptions& options) {
  CHECK_GE(options.poses, 1);
  CHECK_GE(options.grid_size, 2) << "a 1-cell lattice leaves nowhere to move";
  CHECK_GT(options.spacing, 0.0);
  const int size = options.grid_size;
  const std::vector<Eigen::Vector3i> path = SerpentineCells(size);
  const int length = static_cast<int>(path.size());
  const int period = 2 * (length - 1);  // forward then backward, no repeated cell

  Trajectory trajectory;
  int heading = 0;  // the first step is along +x
  Eigen::Vector3i previous = path[0];
  for (int i = 0; i < options.poses; ++i) {
    const int phase = i % period;
    const Eigen::Vector3i& cell = path[phase < length ? phase : period - phase];
    const Eigen::Vector3i step = cell - previous;
    for (int h = 0; h < 4; ++h) {
      if (step.x() == kHeadingDx[h] && step.y() == kHeadingDy[h] && step.z() == 0) {
        heading = h;
      }
    }
    previous = cell;
    Eigen::VectorXd pose(7);
    pose.head<3>() = options.spacing * cell.cast<double>();
    pose.tail<4>() = options.yaw_follows_motion ? YawQuaternion(heading)
                                                : Eigen::Vector4d(0, 0, 0, 1);
    trajectory.poses.push_back(pose);
    trajectory.cells.push_back(
        (static_cast<std::int64_t>(cell.z()) * size + cell.y()) * size + cell.x());
  }
  return trajectory;
}

}  // namespace

PoseGraph GenerateManhattan(const ManhattanOptions& options,
                            PoseGraph* ground_truth) {
  std::uint64_t seed_state = options.seed;
  const Trajectory trajectory = ManhattanTrajectory(options, &seed_state);
  const NoiseModel noise{options.sigma_translation, options.sigma_rotation,
                         options.loop_closure_probability,
                         options.max_loop_closures_per_pose};
  return BuildGraph(VariableType::kPose2, trajectory, noise, &seed_state,
                    ground_truth);
}

PoseGraph GenerateGrid3d(const Grid3dOptions& options, PoseGraph* ground_truth) {
  std::uint64_t seed_state = options.seed;
  SplitMix64(&seed_state);  // the motion stream, unused: the path is fixed
  const Trajectory trajectory = Grid3dTrajectory(options);
  const NoiseModel noise{options.sigma_translation, options.sigma_rotation,
                         options.loop_closure_probability,
                         options.max_loop_closures_per_pose};
  return BuildGraph(VariableType::kPose3, trajectory, noise, &seed_state,
                    ground_truth);
}

}  // namespace csslam
