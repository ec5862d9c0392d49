#include "datasets/vio_generator.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <glog/logging.h>

#include "datasets/pose_ops.h"
#include "datasets/seeded_random.h"

namespace csslam {
namespace {

using Random = SeededRandom;

// How far a door's centre stays from the corners of its wall: the walker's approach
// point in front of it must keep wall_clearance from the side walls too.
double DoorMargin(const VioOptions& o) {
  return std::max(o.wall_clearance, 0.5 * o.door_width) + 0.5;
}

Status Validate(const VioOptions& o) {
  auto error = [](const std::string& what) {
    return Status::Error("VioOptions: " + what);
  };
  if (o.num_keyframes < 2) return error("num_keyframes must be at least 2");
  if (o.rooms_x < 1 || o.rooms_y < 1) return error("rooms_x and rooms_y must be >= 1");
  if (o.rooms_x * o.rooms_y < 2) return error("the floor needs at least two rooms");
  const double room_x = o.floor_size_x / o.rooms_x, room_y = o.floor_size_y / o.rooms_y;
  // A door needs room beside it for the approach (wall_clearance from the side walls).
  const double door_margin = DoorMargin(o);
  if (!(o.wall_clearance > 0.0) || !(o.door_width > 0.0)) {
    return error("wall_clearance and door_width must be positive");
  }
  if (!(std::min(room_x, room_y) > 2.0 * door_margin + 0.1)) {
    return error("rooms too small for their doors and wall_clearance");
  }
  if (!(o.wall_height > 0.0) || !(o.landmark_min_height >= 0.0) ||
      !(o.landmark_max_height > o.landmark_min_height) ||
      !(o.landmark_max_height <= o.wall_height)) {
    return error("landmark heights must satisfy 0 <= min < max <= wall_height");
  }
  if (!(o.landmark_density > 0.0) || !(o.floor_density >= 0.0) || !(o.ceiling_density >= 0.0)) {
    return error("landmark_density must be positive, floor and ceiling densities >= 0");
  }
  if (!(o.keyframe_spacing > 0.0) || !(o.keyframe_spacing_jitter >= 0.0) ||
      !(o.keyframe_spacing_jitter < 1.0)) {
    return error("keyframe_spacing must be positive, its jitter in [0, 1)");
  }
  if (!(o.stride_length > 0.0)) return error("stride_length must be positive");
  if (!(o.intrinsics.minCoeff() > 0.0) || o.image_width < 1 || o.image_height < 1) {
    return error("intrinsics and image size must be positive");
  }
  if (!(o.min_depth > 0.0) || !(o.max_range > o.min_depth)) {
    return error("need 0 < min_depth < max_range");
  }
  if (o.max_observations_per_keyframe < 1 || o.grid_cols < 1 || o.grid_rows < 1) {
    return error("max_observations_per_keyframe and the grid must be >= 1");
  }
  if (!(o.track_survival >= 0.0 && o.track_survival <= 1.0)) {
    return error("track_survival must be in [0, 1]");
  }
  if (!(o.sigma_odometry_translation > 0.0) || !(o.sigma_odometry_yaw > 0.0) ||
      !(o.sigma_odometry_roll_pitch > 0.0) || !(o.sigma_pixel > 0.0) ||
      !(o.sigma_disparity > 0.0) || !(o.stereo_baseline > 0.0)) {
    return error("noise sigmas and the stereo baseline must be positive");
  }
  if (!o.camera_translation.allFinite()) return error("camera_translation not finite");
  return Status::Ok();
}


// Independent random streams, so that e.g. the noise levels do not move the walk.
// The floor's streams (plan, landmarks) are the seed's; a walker's (route, head, front
// end, noise) also depend on its index, walker 0's being the single walk's (the place
// edges' noise uses walker 0's `places`).
struct Streams {
  explicit Streams(std::uint64_t seed, int walker = 0) {
    std::uint64_t state = seed;
    floor_plan = SplitMix64(&state);
    landmarks = SplitMix64(&state);
    std::uint64_t walk = state + static_cast<std::uint64_t>(walker) * 0x9E3779B97F4A7C15ULL;
    route = SplitMix64(&walk);
    head = SplitMix64(&walk);
    front_end = SplitMix64(&walk);
    odometry_noise = SplitMix64(&walk);
    observation_noise = SplitMix64(&walk);
    places = SplitMix64(&walk);
  }
  std::uint64_t floor_plan, landmarks, route, head, front_end, odometry_noise,
      observation_noise, places;
};

struct Door {
  Eigen::Vector2d center;
  Eigen::Vector2d normal;  // unit, from room_a into room_b
  int room_a, room_b;
};

struct FloorPlan {
  std::vector<VioWall> walls;
  std::vector<Door> doors;
  std::vector<std::vector<int>> room_doors;  // door indices of each room
  double room_x = 0.0, room_y = 0.0;
};

// Walls on the room grid: the outer boundary, and each inner wall between two
// adjacent rooms split by its door.
FloorPlan BuildFloorPlan(const VioOptions& o) {
  Random random(Streams(o.seed).floor_plan);
  FloorPlan plan;
  plan.room_x = o.floor_size_x / o.rooms_x;
  plan.room_y = o.floor_size_y / o.rooms_y;
  plan.room_doors.resize(o.rooms_x * o.rooms_y);
  const Eigen::Vector2d corners[4] = {{0.0, 0.0},
                                      {o.floor_size_x, 0.0},
                                      {o.floor_size_x, o.floor_size_y},
                                      {0.0, o.floor_size_y}};
  for (int k = 0; k < 4; ++k) plan.walls.push_back({corners[k], corners[(k + 1) % 4]});

  const double margin = DoorMargin(o), half_door = 0.5 * o.door_width;
  // A wall from `a` to `b` (along unit `along`) with a door between rooms ra and rb.
  auto add_inner_wall = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b,
                            const Eigen::Vector2d& normal, int ra, int rb) {
    const double length = (b - a).norm();
    const Eigen::Vector2d along = (b - a) / length;
    const double t = random.Uniform(margin, length - margin);
    plan.walls.push_back({a, a + (t - half_door) * along});
    plan.walls.push_back({a + (t + half_door) * along, b});
    plan.room_doors[ra].push_back(static_cast<int>(plan.doors.size()));
    plan.room_doors[rb].push_back(static_cast<int>(plan.doors.size()));
    plan.doors.push_back({a + t * along, normal, ra, rb});
  };
  for (int iy = 0; iy < o.rooms_y; ++iy) {
    for (int ix = 1; ix < o.rooms_x; ++ix) {
      const double x = ix * plan.room_x;
      add_inner_wall({x, iy * plan.room_y}, {x, (iy + 1) * plan.room_y}, {1.0, 0.0},
                     iy * o.rooms_x + ix - 1, iy * o.rooms_x + ix);
    }
  }
  for (int iy = 1; iy < o.rooms_y; ++iy) {
    for (int ix = 0; ix < o.rooms_x; ++ix) {
      const double y = iy * plan.room_y;
      add_inner_wall({ix * plan.room_x, y}, {(ix + 1) * plan.room_x, y}, {0.0, 1.0},
                     (iy - 1) * o.rooms_x + ix, iy * o.rooms_x + ix);
    }
  }
  return plan;
}

double Cross(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return a.x() * b.y() - a.y() * b.x();
}

// Whether segments pq and ab touch (touching counts, to be conservative).
bool SegmentsIntersect(const Eigen::Vector2d& p, const Eigen::Vector2d& q,
                       const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const double d1 = Cross(q - p, a - p), d2 = Cross(q - p, b - p);
  const double d3 = Cross(b - a, p - a), d4 = Cross(b - a, q - a);
  if (d1 * d2 > 0.0 || d3 * d4 > 0.0) return false;
  if (d1 == 0.0 && d2 == 0.0) {
    // Collinear: overlap of the projections.
    const Eigen::Vector2d dir = q - p;
    const double ta = dir.dot(a - p), tb = dir.dot(b - p), len = dir.squaredNorm();
    return std::max(ta, tb) >= 0.0 && std::min(ta, tb) <= len;
  }
  return true;
}

// Features: points 1 cm in front of a wall face (so that the segment from a camera
// in front of it to the point crosses no wall, its own included), and on the floor
// and the ceiling, each with its surface's normal.
struct Landmarks {
  std::vector<Eigen::Vector3d> positions;
  std::vector<Eigen::Vector3d> normals;  // of the surface each lies on
  // Buckets of a 1 m grid over the floor, for range queries.
  double cell = 1.0;
  int cells_x = 0, cells_y = 0;
  std::vector<std::vector<int>> buckets;
};

constexpr double kFeatureOffset = 0.01;

Landmarks PlaceLandmarks(const VioOptions& o, const FloorPlan& plan) {
  Random random(Streams(o.seed).landmarks);
  Landmarks landmarks;
  const double height = o.landmark_max_height - o.landmark_min_height;
  auto fill_face = [&](const VioWall& wall, const Eigen::Vector2d& normal) {
    const double length = (wall.b - wall.a).norm();
    const double expected = o.landmark_density * length * height;
    const int count = static_cast<int>(std::floor(expected + random.Uniform()));
    for (int k = 0; k < count; ++k) {
      const Eigen::Vector2d xy =
          wall.a + random.Uniform() * (wall.b - wall.a) + kFeatureOffset * normal;
      const double z = random.Uniform(o.landmark_min_height, o.landmark_max_height);
      landmarks.positions.emplace_back(xy.x(), xy.y(), z);
      landmarks.normals.emplace_back(normal.x(), normal.y(), 0.0);
    }
  };
  // Floor and ceiling, room by room (a room's interior, 1 cm off its walls).
  auto fill_plane = [&](double z, double density, const Eigen::Vector3d& normal) {
    for (int room = 0; room < o.rooms_x * o.rooms_y; ++room) {
      const double x0 = (room % o.rooms_x) * plan.room_x + kFeatureOffset;
      const double y0 = (room / o.rooms_x) * plan.room_y + kFeatureOffset;
      const double sx = plan.room_x - 2 * kFeatureOffset, sy = plan.room_y - 2 * kFeatureOffset;
      const int count = static_cast<int>(std::floor(density * sx * sy + random.Uniform()));
      for (int k = 0; k < count; ++k) {
        landmarks.positions.emplace_back(x0 + sx * random.Uniform(), y0 + sy * random.Uniform(),
                                         z);
        landmarks.normals.push_back(normal);
      }
    }
  };
  const Eigen::Vector2d center(0.5 * o.floor_size_x, 0.5 * o.floor_size_y);
  for (size_t w = 0; w < plan.walls.size(); ++w) {
    const VioWall& wall = plan.walls[w];
    const Eigen::Vector2d along = (wall.b - wall.a).normalized();
    const Eigen::Vector2d normal(-along.y(), along.x());
    if (w < 4) {
      // Outer walls: the inner face only.
      const Eigen::Vector2d mid = 0.5 * (wall.a + wall.b);
      fill_face(wall, normal.dot(center - mid) > 0.0 ? normal : Eigen::Vector2d(-normal));
    } else {
      fill_face(wall, normal);
      fill_face(wall, -normal);
    }
  }
  fill_plane(0.0, o.floor_density, Eigen::Vector3d::UnitZ());
  fill_plane(o.wall_height, o.ceiling_density, -Eigen::Vector3d::UnitZ());
  landmarks.cells_x = static_cast<int>(std::ceil(o.floor_size_x / landmarks.cell)) + 1;
  landmarks.cells_y = static_cast<int>(std::ceil(o.floor_size_y / landmarks.cell)) + 1;
  landmarks.buckets.resize(static_cast<size_t>(landmarks.cells_x) * landmarks.cells_y);
  for (size_t i = 0; i < landmarks.positions.size(); ++i) {
    const int cx = std::clamp(static_cast<int>(landmarks.positions[i].x() / landmarks.cell),
                              0, landmarks.cells_x - 1);
    const int cy = std::clamp(static_cast<int>(landmarks.positions[i].y() / landmarks.cell),
                              0, landmarks.cells_y - 1);
    landmarks.buckets[static_cast<size_t>(cy) * landmarks.cells_x + cx].push_back(
        static_cast<int>(i));
  }
  return landmarks;
}

// The walker's path: waypoints room to room through doors (perpendicular through
// each door's centre), corners rounded by quadratic Béziers, then densely sampled
// with unit tangents.
struct Path {
  std::vector<Eigen::Vector2d> points;
  std::vector<Eigen::Vector2d> tangents;
  std::vector<double> arc;  // cumulative length at each point
};

std::vector<Eigen::Vector2d> RouteWaypoints(const VioOptions& o, const FloorPlan& plan,
                                            const Streams& streams, int start_room,
                                            double length_needed) {
  Random random(streams.route);
  const double c = o.wall_clearance;
  auto random_point_in = [&](int room) {
    const int ix = room % o.rooms_x, iy = room / o.rooms_x;
    return Eigen::Vector2d(random.Uniform(ix * plan.room_x + c, (ix + 1) * plan.room_x - c),
                           random.Uniform(iy * plan.room_y + c, (iy + 1) * plan.room_y - c));
  };
  std::vector<Eigen::Vector2d> waypoints;
  double length = 0.0;
  auto add = [&](const Eigen::Vector2d& p) {
    if (!waypoints.empty()) length += (p - waypoints.back()).norm();
    waypoints.push_back(p);
  };
  std::vector<int> visits(plan.room_doors.size(), 0);
  int room = start_room, previous_room = -1;
  add(Eigen::Vector2d((room % o.rooms_x + 0.5) * plan.room_x,
                      (room / o.rooms_x + 0.5) * plan.room_y));  // the room's centre
  while (length < length_needed) {
    ++visits[room];
    // The next room: not straight back unless it is the only way; half the time the
    // least visited neighbour (so that the whole floor is covered and then revisited),
    // otherwise any.
    std::vector<int> options;
    for (int d : plan.room_doors[room]) {
      const Door& door = plan.doors[d];
      const int next = door.room_a == room ? door.room_b : door.room_a;
      if (next != previous_room || plan.room_doors[room].size() == 1) options.push_back(d);
    }
    CHECK(!options.empty());
    int chosen = options[random.Index(static_cast<int>(options.size()))];
    if (random.Bernoulli(0.5)) {
      int best_visits = -1;
      for (int d : options) {
        const Door& door = plan.doors[d];
        const int next = door.room_a == room ? door.room_b : door.room_a;
        if (best_visits < 0 || visits[next] < best_visits) {
          best_visits = visits[next];
          chosen = d;
        }
      }
    }
    const Door& door = plan.doors[chosen];
    const Eigen::Vector2d into = door.room_a == room ? door.normal : Eigen::Vector2d(-door.normal);
    const Eigen::Vector2d approach = door.center - c * into;
    // 1-2 stops in the room, drawn together (best of a few tries) so that the walk
    // turns by at most ~90 deg at each waypoint and legs are long enough to round the
    // corners: a person walks in smooth arcs, not back and forth.
    const int stops = 1 + random.Index(2);
    const Eigen::Vector2d here = waypoints.back();
    const Eigen::Vector2d heading_in =
        waypoints.size() >= 2 ? (here - waypoints[waypoints.size() - 2]).normalized()
                              : Eigen::Vector2d(1.0, 0.0);
    std::vector<Eigen::Vector2d> best;
    double best_cost = std::numeric_limits<double>::infinity();
    for (int attempt = 0; attempt < 400 && best_cost > 0.0; ++attempt) {
      // Half the tries with the other number of stops, when the first is hard to fit.
      const int count = attempt < 200 ? stops : 3 - stops;
      std::vector<Eigen::Vector2d> chain = {here};
      for (int k = 0; k < count; ++k) chain.push_back(random_point_in(room));
      chain.push_back(approach);
      chain.push_back(door.center + c * into);
      double cost = 0.0;
      Eigen::Vector2d direction = heading_in;
      for (size_t k = 1; k < chain.size(); ++k) {
        const Eigen::Vector2d leg = chain[k] - chain[k - 1];
        const double length = leg.norm();
        if (k + 1 < chain.size()) cost += std::max(0.0, 3.0 - length);
        if (length < 1e-9) continue;
        const double turn =
            std::acos(std::clamp(direction.dot(leg / length), -1.0, 1.0));
        cost += std::max(0.0, turn - 0.5 * M_PI);
        direction = leg / length;
      }
      if (cost < best_cost) {
        best_cost = cost;
        best.assign(chain.begin() + 1, chain.begin() + 1 + count);
      }
    }
    for (const Eigen::Vector2d& stop : best) add(stop);
    add(approach);
    add(door.center + c * into);
    previous_room = room;
    room = door.room_a == room ? door.room_b : door.room_a;
  }
  return waypoints;
}

Path SmoothPath(const std::vector<Eigen::Vector2d>& w) {
  constexpr double kCornerRadius = 1.5;  // how far before a corner the turn starts
  constexpr double kStep = 0.02;         // sampling of the curve (m)
  Path path;
  auto push = [&](const Eigen::Vector2d& p, const Eigen::Vector2d& tangent) {
    if (!path.points.empty()) {
      const double ds = (p - path.points.back()).norm();
      if (ds < 1e-9) return;
      path.arc.push_back(path.arc.back() + ds);
    } else {
      path.arc.push_back(0.0);
    }
    path.points.push_back(p);
    path.tangents.push_back(tangent.normalized());
  };
  auto line = [&](const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
    const double length = (b - a).norm();
    if (length < 1e-9) return;
    const int n = std::max(1, static_cast<int>(std::ceil(length / kStep)));
    for (int k = 0; k <= n; ++k) push(a + (b - a) * (static_cast<double>(k) / n), b - a);
  };
  const int n = static_cast<int>(w.size());
  Eigen::Vector2d start = w[0];
  for (int i = 1; i < n; ++i) {
    if (i == n - 1) {
      line(start, w[i]);
      break;
    }
    // Round the corner at w[i]: from p0 on the incoming leg to p2 on the outgoing one,
    // at most half of either leg so that consecutive turns do not overlap.
    const double in = (w[i] - w[i - 1]).norm(), out = (w[i + 1] - w[i]).norm();
    const double r = std::min({kCornerRadius, 0.5 * in, 0.5 * out});
    const Eigen::Vector2d p0 = w[i] + r * (w[i - 1] - w[i]).normalized();
    const Eigen::Vector2d p2 = w[i] + r * (w[i + 1] - w[i]).normalized();
    line(start, p0);
    const Eigen::Vector2d& p1 = w[i];
    const int m = std::max(2, static_cast<int>(std::ceil(2.0 * r / kStep)));
    for (int k = 0; k <= m; ++k) {
      const double t = static_cast<double>(k) / m;
      const Eigen::Vector2d p = (1 - t) * (1 - t) * p0 + 2 * t * (1 - t) * p1 + t * t * p2;
      Eigen::Vector2d tangent = 2 * (1 - t) * (p1 - p0) + 2 * t * (p2 - p1);
      if (tangent.norm() < 1e-12) tangent = p2 - p0;  // a full reversal
      push(p, tangent);
    }
    start = p2;
  }
  return path;
}

// Smooth head motion along the path: a sum of two sinusoids of the arc length.
struct Wobble {
  double amplitude = 0.0, period1 = 1.0, period2 = 1.0, phase1 = 0.0, phase2 = 0.0;
  double operator()(double s) const {
    return amplitude * (0.6 * std::sin(2 * M_PI * s / period1 + phase1) +
                        0.4 * std::sin(2 * M_PI * s / period2 + phase2));
  }
};

// Body poses [x y z qx qy qz qw] in the world, one per keyframe.
Status WalkKeyframes(const VioOptions& o, const FloorPlan& plan, const Streams& streams,
                     int start_room, std::vector<Eigen::Matrix<double, 7, 1>>* poses) {
  const double length_needed =
      (o.num_keyframes + 1) * o.keyframe_spacing * (1.0 + o.keyframe_spacing_jitter) + 1.0;
  // Rounding corners shortens the route: ask for more than needed.
  const Path path =
      SmoothPath(RouteWaypoints(o, plan, streams, start_room, 1.25 * length_needed + 20.0));
  if (path.arc.back() < length_needed - 1.0) {
    return Status::Error("VioOptions: could not generate a long enough walk");
  }
  Random random(streams.head);
  auto wobble = [&](double amplitude, double period1, double period2) {
    Wobble w{amplitude, period1, period2, random.Uniform(0, 2 * M_PI),
             random.Uniform(0, 2 * M_PI)};
    return w;
  };
  const Wobble yaw = wobble(o.look_around_yaw, 9.0, 23.0);
  const Wobble pitch = wobble(o.head_pitch, 7.0, 17.0);
  const Wobble roll = wobble(o.head_roll, o.stride_length, 11.0);
  const double bob_phase = random.Uniform(0, 2 * M_PI);

  poses->clear();
  double s = 0.0;
  size_t segment = 0;
  for (int k = 0; k < o.num_keyframes; ++k) {
    if (k > 0) {
      s += o.keyframe_spacing *
           (1.0 + o.keyframe_spacing_jitter * (2.0 * random.Uniform() - 1.0));
    }
    while (segment + 2 < path.arc.size() && path.arc[segment + 1] < s) ++segment;
    const double t = std::clamp(
        (s - path.arc[segment]) / (path.arc[segment + 1] - path.arc[segment]), 0.0, 1.0);
    const Eigen::Vector2d xy =
        (1 - t) * path.points[segment] + t * path.points[segment + 1];
    const Eigen::Vector2d tangent =
        ((1 - t) * path.tangents[segment] + t * path.tangents[segment + 1]).normalized();
    const double heading = std::atan2(tangent.y(), tangent.x()) + yaw(s);
    const double z = o.head_height +
                     o.head_bob * std::sin(4 * M_PI * s / o.stride_length + bob_phase);
    // Yaw about the world's up axis, then pitch (positive looks down), then roll.
    const Eigen::Quaterniond q =
        (Eigen::AngleAxisd(heading, Eigen::Vector3d::UnitZ()) *
         Eigen::AngleAxisd(pitch(s), Eigen::Vector3d::UnitY()) *
         Eigen::AngleAxisd(roll(s), Eigen::Vector3d::UnitX()))
            .normalized();
    Eigen::Matrix<double, 7, 1> pose;
    pose << xy.x(), xy.y(), z, q.x(), q.y(), q.z(), q.w();
    poses->push_back(pose);
  }
  return Status::Ok();
}

struct Camera {
  Eigen::Vector3d center;
  Eigen::Matrix3d rotation;  // camera -> world
};

Camera CameraOf(const Eigen::Matrix<double, 7, 1>& body, const Eigen::VectorXd& offset) {
  const Eigen::Quaterniond q_wb(body[6], body[3], body[4], body[5]);
  const Eigen::Quaterniond q_bc(offset[6], offset[3], offset[4], offset[5]);
  Camera camera;
  camera.center = body.head<3>() + q_wb * offset.head<3>();
  camera.rotation = (q_wb * q_bc).toRotationMatrix();
  return camera;
}

// A visible landmark: its index and where it falls in the image.
struct Sighting {
  int landmark;
  double u, v;
};

// Landmarks in range, in front, inside the image, not seen at a grazing angle
// (< 10 deg to their surface) and with no wall between.
std::vector<Sighting> Visible(const VioOptions& o, const FloorPlan& plan,
                              const Landmarks& landmarks, const Camera& camera) {
  constexpr double kMinGrazingCosine = 0.17365;  // cos(80 deg) to the surface normal
  std::vector<Sighting> visible;
  const double fx = o.intrinsics[0], fy = o.intrinsics[1], cx = o.intrinsics[2],
               cy = o.intrinsics[3];
  const Eigen::Vector2d eye = camera.center.head<2>();
  const int x0 = std::max(0, static_cast<int>((eye.x() - o.max_range) / landmarks.cell));
  const int x1 = std::min(landmarks.cells_x - 1,
                          static_cast<int>((eye.x() + o.max_range) / landmarks.cell));
  const int y0 = std::max(0, static_cast<int>((eye.y() - o.max_range) / landmarks.cell));
  const int y1 = std::min(landmarks.cells_y - 1,
                          static_cast<int>((eye.y() + o.max_range) / landmarks.cell));
  const Eigen::Matrix3d world_to_camera = camera.rotation.transpose();
  for (int gy = y0; gy <= y1; ++gy) {
    for (int gx = x0; gx <= x1; ++gx) {
      for (int i : landmarks.buckets[static_cast<size_t>(gy) * landmarks.cells_x + gx]) {
        const Eigen::Vector3d d = landmarks.positions[i] - camera.center;
        const double distance = d.norm();
        if (distance > o.max_range) continue;
        const Eigen::Vector3d p = world_to_camera * d;
        if (p.z() < o.min_depth) continue;
        const double u = fx * p.x() / p.z() + cx, v = fy * p.y() / p.z() + cy;
        if (u < 0.0 || u >= o.image_width || v < 0.0 || v >= o.image_height) continue;
        if (-d.dot(landmarks.normals[i]) < kMinGrazingCosine * distance) continue;
        const Eigen::Vector2d target = landmarks.positions[i].head<2>();
        bool occluded = false;
        for (const VioWall& wall : plan.walls) {
          if (SegmentsIntersect(eye, target, wall.a, wall.b)) {
            occluded = true;
            break;
          }
        }
        if (!occluded) visible.push_back({i, u, v});
      }
    }
  }
  return visible;
}

// The front end's choice among the visible landmarks: ranked within each image cell
// (surviving tracks first, then new features, each in random order), then rank 1 of
// every cell before rank 2 of any, tracks before new ones within a rank.
std::vector<int> SelectObservations(const VioOptions& o, const std::vector<Sighting>& visible,
                                    const std::vector<char>& tracked_before,
                                    Random* random) {
  struct Candidate {
    int landmark, cell, rank;
    bool tracked;
    double tiebreak;
  };
  std::vector<Candidate> candidates;
  candidates.reserve(visible.size());
  for (const Sighting& s : visible) {
    const int col = std::min(o.grid_cols - 1, static_cast<int>(s.u * o.grid_cols / o.image_width));
    const int row =
        std::min(o.grid_rows - 1, static_cast<int>(s.v * o.grid_rows / o.image_height));
    const bool tracked = tracked_before[s.landmark] && random->Bernoulli(o.track_survival);
    candidates.push_back({s.landmark, row * o.grid_cols + col, 0, tracked, random->Uniform()});
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.cell != b.cell) return a.cell < b.cell;
    if (a.tracked != b.tracked) return a.tracked;
    return a.tiebreak < b.tiebreak;
  });
  for (size_t k = 0; k < candidates.size(); ++k) {
    candidates[k].rank =
        k > 0 && candidates[k - 1].cell == candidates[k].cell ? candidates[k - 1].rank + 1 : 0;
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.rank != b.rank) return a.rank < b.rank;
    if (a.tracked != b.tracked) return a.tracked;
    return a.tiebreak < b.tiebreak;
  });
  std::vector<int> chosen;
  for (size_t k = 0; k < candidates.size() &&
                     static_cast<int>(chosen.size()) < o.max_observations_per_keyframe;
       ++k) {
    chosen.push_back(candidates[k].landmark);
  }
  std::sort(chosen.begin(), chosen.end());
  return chosen;
}

Eigen::Quaterniond RotationVectorToQuaternion(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle == 0.0) return Eigen::Quaterniond::Identity();
  return Eigen::Quaterniond(Eigen::AngleAxisd(angle, w / angle));
}

Eigen::Matrix<double, 7, 1> Compose(const Eigen::Matrix<double, 7, 1>& a,
                                    const Eigen::Matrix<double, 7, 1>& b) {
  const Eigen::Quaterniond qa(a[6], a[3], a[4], a[5]), qb(b[6], b[3], b[4], b[5]);
  const Eigen::Quaterniond q = (qa * qb).normalized();
  Eigen::Matrix<double, 7, 1> out;
  out.head<3>() = a.head<3>() + qa * b.head<3>();
  out.tail<4>() = q.coeffs();
  return out;
}

Eigen::Matrix<double, 7, 1> Between(const Eigen::Matrix<double, 7, 1>& a,
                                    const Eigen::Matrix<double, 7, 1>& b) {
  const Eigen::Quaterniond qa(a[6], a[3], a[4], a[5]), qb(b[6], b[3], b[4], b[5]);
  const Eigen::Quaterniond q = (qa.conjugate() * qb).normalized();
  Eigen::Matrix<double, 7, 1> out;
  out.head<3>() = qa.conjugate() * (b.head<3>() - a.head<3>());
  out.tail<4>() = q.coeffs();
  return out;
}

// Σ = σa² a aᵀ + σb² (I − a aᵀ) for a unit axis a, its inverse, and a draw from it.
Eigen::Matrix3d AxialInformation(const Eigen::Vector3d& axis, double sigma_axis,
                                 double sigma_across) {
  const Eigen::Matrix3d along = axis * axis.transpose();
  Eigen::Matrix3d information = along / (sigma_axis * sigma_axis) +
                                (Eigen::Matrix3d::Identity() - along) /
                                    (sigma_across * sigma_across);
  return 0.5 * (information + information.transpose());
}
Eigen::Vector3d AxialNoise(const Eigen::Vector3d& axis, double sigma_axis,
                           double sigma_across, Random* random) {
  const Eigen::Vector3d g = random->Gaussian3();
  const double a = axis.dot(g);
  return sigma_across * (g - a * axis) + sigma_axis * a * axis;
}

}  // namespace

Eigen::VectorXd VioCameraOffset(const VioOptions& options) {
  // Columns of R_bc are the camera axes in the body frame: x = -y_b, y = -z_b,
  // z = x_b; its quaternion is exactly (-1/2, 1/2, -1/2, 1/2).
  Eigen::VectorXd offset(7);
  offset << options.camera_translation, -0.5, 0.5, -0.5, 0.5;
  return offset;
}

Status VioFloorPlan(const VioOptions& options, std::vector<VioWall>* walls) {
  CHECK(walls != nullptr);
  const Status status = Validate(options);
  if (!status.ok()) return status;
  *walls = BuildFloorPlan(options).walls;
  return Status::Ok();
}

namespace {

// One walker's graph on the floor (world frame), as GenerateVio documents it; `truth`
// gets its true keyframes.
Status GenerateWalk(const VioOptions& o, const FloorPlan& plan, const Landmarks& landmarks,
                    int walker, int start_room, PoseGraph* noisy, PoseGraph* ground_truth,
                    std::vector<Eigen::Matrix<double, 7, 1>>* truth_out) {
  const Streams streams(o.seed, walker);
  std::vector<Eigen::Matrix<double, 7, 1>>& truth = *truth_out;
  const Status walked = WalkKeyframes(o, plan, streams, start_room, &truth);
  if (!walked.ok()) return walked;
  const int num_keyframes = o.num_keyframes;
  const Eigen::VectorXd offset = VioCameraOffset(o);

  // The front end on the true geometry: which landmark each keyframe observes.
  std::vector<Camera> cameras;
  std::vector<std::vector<int>> observed(num_keyframes);
  {
    Random random(streams.front_end);
    std::vector<char> tracked(landmarks.positions.size(), 0);
    for (int k = 0; k < num_keyframes; ++k) {
      cameras.push_back(CameraOf(truth[k], offset));
      const std::vector<Sighting> visible = Visible(o, plan, landmarks, cameras[k]);
      observed[k] = SelectObservations(o, visible, tracked, &random);
      if (k > 0) {
        for (int i : observed[k - 1]) tracked[i] = 0;
      }
      for (int i : observed[k]) tracked[i] = 1;
    }
  }

  // Keep landmarks seen twice over some baseline; number them by first sighting.
  const int num_candidates = static_cast<int>(landmarks.positions.size());
  std::vector<int> first_keyframe(num_candidates, -1), count(num_candidates, 0);
  std::vector<double> baseline(num_candidates, 0.0);
  for (int k = 0; k < num_keyframes; ++k) {
    for (int i : observed[k]) {
      if (first_keyframe[i] < 0) first_keyframe[i] = k;
      ++count[i];
      baseline[i] = std::max(
          baseline[i], (cameras[k].center - cameras[first_keyframe[i]].center).norm());
    }
  }
  std::vector<Key> id(num_candidates, -1);
  Key next_id = num_keyframes;
  for (int k = 0; k < num_keyframes; ++k) {
    for (int i : observed[k]) {  // ascending candidate index within a keyframe
      if (id[i] < 0 && count[i] >= 2 && baseline[i] >= o.min_landmark_baseline) {
        id[i] = next_id++;
      }
    }
  }

  // Edges in time order, with the noise their information states.
  Random odometry_random(streams.odometry_noise);
  Random observation_random(streams.observation_noise);
  const bool pixel = o.observation == VioOptions::Observation::kPixel;
  const double fx = o.intrinsics[0], fy = o.intrinsics[1];
  const Eigen::VectorXd intrinsics = o.intrinsics;
  PoseGraph graph;
  std::vector<Eigen::Matrix<double, 7, 1>> noisy_poses(num_keyframes);
  noisy_poses[0] = truth[0];
  // kPixel initial guesses: each landmark's rays in the noisy cameras of its first track.
  constexpr int kFirstTrackKeyframes = 20;
  struct Rays {
    Eigen::Matrix3d normal = Eigen::Matrix3d::Zero();  // Σ (I − r rᵀ)
    Eigen::Vector3d rhs = Eigen::Vector3d::Zero();     // Σ (I − r rᵀ) c
    int count = 0;
    void Add(const Eigen::Vector3d& ray, const Eigen::Vector3d& center) {
      const Eigen::Matrix3d projector = Eigen::Matrix3d::Identity() - ray * ray.transpose();
      normal += projector;
      rhs += projector * center;
      ++count;
    }
  };
  struct PixelLandmark {
    Rays first_track, all;
    Eigen::Vector3d first_ray, first_center;
  };
  std::vector<PixelLandmark> pixel_landmarks(pixel ? next_id - num_keyframes : 0);
  std::map<Key, Eigen::Vector3d> noisy_landmarks;

  auto add_edge = [&graph](Edge edge) {
    edge.id = static_cast<std::int64_t>(graph.edges.size());
    edge.type = VariableType::kPose3;
    graph.edges.push_back(std::move(edge));
  };
  for (int k = 0; k < num_keyframes; ++k) {
    if (k > 0) {
      const Eigen::Matrix<double, 7, 1> between = Between(truth[k - 1], truth[k]);
      const Eigen::Quaterniond q_world(truth[k - 1][6], truth[k - 1][3], truth[k - 1][4],
                                       truth[k - 1][5]);
      const Eigen::Vector3d up = q_world.conjugate() * Eigen::Vector3d::UnitZ();
      const Eigen::Vector3d dt = o.sigma_odometry_translation * odometry_random.Gaussian3();
      const Eigen::Vector3d dtheta = AxialNoise(up, o.sigma_odometry_yaw,
                                                o.sigma_odometry_roll_pitch, &odometry_random);
      Edge edge;
      edge.from = k - 1;
      edge.to = k;
      edge.kind = EdgeKind::kRelativePose;
      Eigen::VectorXd measurement(7);
      measurement.head<3>() = between.head<3>() + dt;
      const Eigen::Quaterniond q_true(between[6], between[3], between[4], between[5]);
      measurement.tail<4>() = (RotationVectorToQuaternion(dtheta) * q_true).normalized().coeffs();
      edge.measurement = measurement;
      const double inverse_t = 1.0 / o.sigma_odometry_translation;
      Eigen::MatrixXd information = Eigen::MatrixXd::Zero(6, 6);
      information.topLeftCorner<3, 3>().diagonal().setConstant(inverse_t * inverse_t);
      information.bottomRightCorner<3, 3>() =
          AxialInformation(up, o.sigma_odometry_yaw, o.sigma_odometry_roll_pitch);
      edge.information = information;
      noisy_poses[k] = Compose(noisy_poses[k - 1], measurement);
      add_edge(std::move(edge));
    }
    const Camera noisy_camera = CameraOf(noisy_poses[k], offset);
    const Eigen::Matrix3d world_to_camera = cameras[k].rotation.transpose();
    std::vector<std::pair<Key, int>> kept;  // (id, candidate): edges by ascending id
    for (int i : observed[k]) {
      if (id[i] >= 0) kept.emplace_back(id[i], i);
    }
    std::sort(kept.begin(), kept.end());
    for (const auto& [landmark_id, i] : kept) {
      const Eigen::Vector3d p = world_to_camera * (landmarks.positions[i] - cameras[k].center);
      Edge edge;
      edge.from = k;
      edge.to = id[i];
      edge.sensor_offset = offset;
      if (pixel) {
        edge.kind = EdgeKind::kPixel;
        edge.intrinsics = intrinsics;
        Eigen::VectorXd measurement(2);
        measurement << fx * p.x() / p.z() + o.intrinsics[2] +
                           o.sigma_pixel * observation_random.Gaussian(),
            fy * p.y() / p.z() + o.intrinsics[3] + o.sigma_pixel * observation_random.Gaussian();
        edge.measurement = measurement;
        const double inverse = 1.0 / o.sigma_pixel;
        edge.information = Eigen::MatrixXd::Identity(2, 2) * (inverse * inverse);
        PixelLandmark& rays = pixel_landmarks[static_cast<size_t>(id[i] - num_keyframes)];
        const Eigen::Vector3d ray =
            (noisy_camera.rotation *
             Eigen::Vector3d((measurement[0] - o.intrinsics[2]) / fx,
                             (measurement[1] - o.intrinsics[3]) / fy, 1.0))
                .normalized();
        if (rays.all.count == 0) {
          rays.first_ray = ray;
          rays.first_center = noisy_camera.center;
        }
        rays.all.Add(ray, noisy_camera.center);
        if (k - first_keyframe[i] < kFirstTrackKeyframes) {
          rays.first_track.Add(ray, noisy_camera.center);
        }
      } else {
        edge.kind = EdgeKind::kPosePoint;
        const double distance = p.norm();
        const double sigma_along =
            distance * distance * o.sigma_disparity / (fx * o.stereo_baseline);
        const double sigma_across = distance * o.sigma_pixel / fx;
        const Eigen::Vector3d ray = p / distance;
        const Eigen::Vector3d measured =
            p + AxialNoise(ray, sigma_along, sigma_across, &observation_random);
        edge.measurement = measured;
        edge.information = AxialInformation(ray, sigma_along, sigma_across);
        if (!noisy_landmarks.count(edge.to)) {
          noisy_landmarks[edge.to] = noisy_camera.center + noisy_camera.rotation * measured;
        }
      }
      add_edge(std::move(edge));
    }
  }
  // kPixel: midpoint triangulation of the first track's rays (drift-free), or of all
  // rays when the first track has too little parallax (smallest eigenvalue of
  // Σ (I − r rᵀ) about the squared parallax angle); the depth along the first ray
  // clamped to the camera's range, as a front end rejects a wild triangulation.
  constexpr double kMinParallaxSquared = 1e-4;  // (0.6 deg)²
  for (size_t slot = 0; slot < pixel_landmarks.size(); ++slot) {
    const PixelLandmark& rays = pixel_landmarks[slot];
    auto parallax = [](const Rays& r) {
      return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(r.normal).eigenvalues()[0];
    };
    const Rays& used = rays.first_track.count >= 2 &&
                               parallax(rays.first_track) >= kMinParallaxSquared
                           ? rays.first_track
                           : rays.all;
    const Eigen::Vector3d point = used.normal.ldlt().solve(used.rhs);
    double depth = rays.first_ray.dot(point - rays.first_center);
    if (!std::isfinite(depth)) depth = o.max_range;
    depth = std::clamp(depth, o.min_depth, o.max_range);
    noisy_landmarks[static_cast<Key>(slot) + num_keyframes] =
        rays.first_center + depth * rays.first_ray;
  }

  for (int k = 0; k < num_keyframes; ++k) {
    graph.vertices[k] = Vertex{VariableType::kPose3, noisy_poses[k]};
  }
  for (const auto& [key, value] : noisy_landmarks) {
    graph.vertices[key] = Vertex{VariableType::kPoint3, value};
  }
  if (ground_truth != nullptr) {
    for (int k = 0; k < num_keyframes; ++k) {
      ground_truth->vertices[k] = Vertex{VariableType::kPose3, truth[k]};
    }
    for (int i = 0; i < num_candidates; ++i) {
      if (id[i] >= 0) {
        ground_truth->vertices[id[i]] = Vertex{VariableType::kPoint3, landmarks.positions[i]};
      }
    }
    ground_truth->edges = graph.edges;
  }
  *noisy = std::move(graph);
  return Status::Ok();
}

// `graph` moved rigidly so that its keyframe 0 is the identity (`first`: keyframe 0's
// value there), a device's own frame.
void Reanchor(const Eigen::VectorXd& first, PoseGraph* graph) {
  const Eigen::VectorXd inverse = InversePose(VariableType::kPose3, first);
  for (auto& [key, vertex] : graph->vertices) {
    vertex.value = MoveRigidly(VariableType::kPose3, vertex.type, inverse, vertex.value);
  }
}

}  // namespace

Status GenerateVio(const VioOptions& o, PoseGraph* noisy, PoseGraph* ground_truth) {
  CHECK(noisy != nullptr);
  *noisy = PoseGraph();
  if (ground_truth != nullptr) *ground_truth = PoseGraph();
  const Status valid = Validate(o);
  if (!valid.ok()) return valid;
  const FloorPlan plan = BuildFloorPlan(o);
  const Landmarks landmarks = PlaceLandmarks(o, plan);
  std::vector<Eigen::Matrix<double, 7, 1>> truth;
  return GenerateWalk(o, plan, landmarks, 0, 0, noisy, ground_truth, &truth);
}

Status GenerateVioWalkers(const VioOptions& o, const VioWalkersOptions& w,
                          MultiDeviceGraph* noisy, MultiDeviceGraph* ground_truth,
                          std::vector<Eigen::VectorXd>* starts) {
  CHECK(noisy != nullptr);
  *noisy = MultiDeviceGraph();
  if (ground_truth != nullptr) *ground_truth = MultiDeviceGraph();
  if (starts != nullptr) starts->clear();
  const Status valid = Validate(o);
  if (!valid.ok()) return valid;
  const auto error = [](const std::string& what) {
    return Status::Error("VioWalkersOptions: " + what);
  };
  if (w.walkers < 1 || w.walkers > 64) return error("walkers must be in [1, 64]");
  if (!(w.place_radius > 0.0)) return error("place_radius must be positive");
  if (!(w.place_max_angle_rad > 0.0)) return error("place_max_angle_rad must be positive");
  if (w.place_min_spacing < 1) return error("place_min_spacing must be >= 1");
  if (!(w.sigma_place_translation > 0.0) || !(w.sigma_place_rotation > 0.0)) {
    return error("the place edges' sigmas must be positive");
  }
  const FloorPlan plan = BuildFloorPlan(o);
  const Landmarks landmarks = PlaceLandmarks(o, plan);
  const int rooms = o.rooms_x * o.rooms_y;
  std::vector<std::vector<Eigen::Matrix<double, 7, 1>>> truth(w.walkers);
  for (int k = 0; k < w.walkers; ++k) {
    PoseGraph device, device_truth;
    const Status walked = GenerateWalk(o, plan, landmarks, k, k * rooms / w.walkers, &device,
                                       &device_truth, &truth[k]);
    if (!walked.ok()) return walked;
    // The noisy walk starts at the true keyframe 0, so one motion re-anchors both.
    Reanchor(truth[k][0], &device);
    Reanchor(truth[k][0], &device_truth);
    noisy->devices.push_back(std::move(device));
    if (starts != nullptr) starts->push_back(truth[k][0]);
    if (ground_truth != nullptr) ground_truth->devices.push_back(std::move(device_truth));
  }

  // Place recognition: keyframe j of walker b against walker a's (a < b), the nearest
  // true position within place_radius whose heading (body x axes) is within
  // place_max_angle_rad; at most one match per place_min_spacing of b's keyframes.
  Random random(Streams(o.seed).places);
  const double inverse_t = 1.0 / w.sigma_place_translation;
  const double inverse_r = 1.0 / w.sigma_place_rotation;
  Eigen::MatrixXd information = Eigen::MatrixXd::Zero(6, 6);
  information.topLeftCorner<3, 3>().diagonal().setConstant(inverse_t * inverse_t);
  information.bottomRightCorner<3, 3>().diagonal().setConstant(inverse_r * inverse_r);
  const auto forward = [](const Eigen::Matrix<double, 7, 1>& pose) {
    return Eigen::Quaterniond(pose[6], pose[3], pose[4], pose[5]) * Eigen::Vector3d::UnitX();
  };
  for (int b = 1; b < w.walkers; ++b) {
    for (int a = 0; a < b; ++a) {
      int last = -w.place_min_spacing;
      for (int j = 0; j < o.num_keyframes; ++j) {
        if (j - last < w.place_min_spacing) continue;
        int best = -1;
        double best_distance = w.place_radius;
        for (int i = 0; i < o.num_keyframes; ++i) {
          const double distance = (truth[a][i].head<3>() - truth[b][j].head<3>()).norm();
          if (distance > best_distance) continue;
          const double cosine = std::clamp(forward(truth[a][i]).dot(forward(truth[b][j])), -1.0, 1.0);
          if (std::acos(cosine) > w.place_max_angle_rad) continue;
          best = i;
          best_distance = distance;
        }
        if (best < 0) continue;
        last = j;
        const Eigen::Matrix<double, 7, 1> between = Between(truth[a][best], truth[b][j]);
        Eigen::VectorXd measurement(7);
        measurement.head<3>() =
            between.head<3>() + w.sigma_place_translation * random.Gaussian3();
        const Eigen::Quaterniond q_true(between[6], between[3], between[4], between[5]);
        measurement.tail<4>() =
            (RotationVectorToQuaternion(w.sigma_place_rotation * random.Gaussian3()) * q_true)
                .normalized()
                .coeffs();
        InterDeviceEdge inter;
        inter.from = DeviceKey{a, best};
        inter.to = DeviceKey{b, j};
        inter.edge.id = static_cast<std::int64_t>(noisy->inter_device.size());
        inter.edge.type = VariableType::kPose3;
        inter.edge.kind = EdgeKind::kRelativePose;
        inter.edge.from = best;
        inter.edge.to = j;
        inter.edge.measurement = measurement;
        inter.edge.information = information;
        noisy->inter_device.push_back(inter);
      }
    }
  }
  if (ground_truth != nullptr) ground_truth->inter_device = noisy->inter_device;
  return Status::Ok();
}

}  // namespace csslam
