#ifndef CSSLAM_DATASETS_VIO_GENERATOR_H_
#define CSSLAM_DATASETS_VIO_GENERATOR_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "datasets/multi_device.h"
#include "datasets/pose_graph.h"
#include "base/status.h"

namespace csslam {

// A visual-inertial-style data set in the spirit of the paper's headset benchmark: a
// person walks through a multi-room floor, revisiting rooms; keyframes carry VIO
// odometry between consecutive keyframes and observations of wall landmarks, whose
// data association (outliers left out) is what closes the loops.
//
// World frame: x east, y north, z up (gravity along -z); the floor is
// [0, floor_size_x] x [0, floor_size_y], walls are full-height vertical planes.
// Body frame (a keyframe's pose): x forward, y left, z up, at head height.
// Camera (sensor) frame: z along the optical axis, x right, y down in the image; the
// body -> camera offset is `camera_translation` and the fixed rotation taking body x
// to camera z, body -y to camera x and body -z to camera y; every observation edge
// carries it as its sensor_offset.
//
// The graph:
//  - Keyframes: VERTEX_SE3:QUAT ids 0..num_keyframes-1 in time order.
//  - Landmarks: VERTEX_TRACKXYZ ids num_keyframes.. numbered in order of first
//    observation; only landmarks seen from at least two keyframes spanning
//    `min_landmark_baseline` are kept (a front end keeps tracked features).
//  - Edges in time order: for keyframe i >= 1 the odometry edge i-1 -> i
//    (EDGE_SE3:QUAT), then keyframe i's observations by ascending landmark id
//    (EDGE_SE3_TRACKXYZ for kPoint, EDGE_SE3_XYZ_PIXEL for kPixel).
//  - Noise, each measurement drawn from exactly the Gaussian its information states
//    (evaluated at the true values):
//    odometry: measured translation = true + δt, measured rotation = Exp(δθ)·true, so
//      the error of docs/concepts.md at the truth is (−δt, δθ); δt ~ N(0, σt² I), δθ ~
//      N(0, σrp² I + (σyaw² − σrp²) g gᵀ) with g the world's up axis in keyframe i's
//      frame (a gravity-aligned VIO: yaw drifts, roll and pitch are observed).
//    point: the landmark in the camera frame plus noise along the viewing ray of
//      σ = d² σdisparity / (fx · stereo_baseline) (stereo depth) and across it of
//      σ = d · σpixel / fx, d the distance.
//    pixel: the pinhole projection plus N(0, σpixel² I).
//  - Noisy graph values: keyframes composed from the noisy odometry starting at the
//    true keyframe 0; landmarks (kPoint) from their first observation (noisy
//    keyframe ⊕ camera offset ⊕ measured point); (kPixel) the midpoint
//    triangulation of the measured rays of their first track (20 keyframes; all
//    rays if those lack parallax) in the noisy keyframes, its depth along the first
//    ray clamped to [min_depth, max_range]. With drift, later (loop-closing)
//    cameras can see such a guess behind them.
//  - Ground truth: the same edges with the true values.
// Deterministic for a seed, bit for bit across platforms (std::mt19937_64 and a
// hand-written Box-Muller, as the other generators; given the same libm results
// for sin, cos, log and atan2).
struct VioOptions {
  enum class Observation { kPoint, kPixel };

  std::uint64_t seed = 1;
  int num_keyframes = 3000;            // >= 2
  Observation observation = Observation::kPoint;

  // Floor plan: rooms_x x rooms_y equal rooms, a door in every wall between two
  // adjacent rooms at a random place along it.
  double floor_size_x = 50.0;          // metres
  double floor_size_y = 70.0;
  int rooms_x = 4;
  int rooms_y = 5;
  double wall_height = 3.0;
  double door_width = 1.2;
  // Candidate landmarks per square metre of wall face (both faces of inner walls),
  // of floor and of ceiling, placed uniformly; only those observed enough are kept.
  // (Floor and ceiling features keep the middle of a large room observable.)
  double landmark_density = 20.0;
  double floor_density = 2.0;
  double ceiling_density = 2.0;
  double landmark_min_height = 0.1;
  double landmark_max_height = 2.9;

  // Walk: room to room through doors along a random route (no immediate return),
  // 1-2 random waypoints per room, corners rounded, one keyframe every
  // `keyframe_spacing` metres of path (±keyframe_spacing_jitter, relative).
  double keyframe_spacing = 0.4;
  double keyframe_spacing_jitter = 0.1;
  double wall_clearance = 1.0;         // waypoints stay this far from walls
  double head_height = 1.65;
  double head_bob = 0.02;              // amplitude (m), period one stride
  double stride_length = 1.4;
  double look_around_yaw = 0.3;        // head yaw amplitude around the path (rad)
  double head_pitch = 0.08;            // amplitudes (rad)
  double head_roll = 0.03;

  // Camera: pinhole [fx fy cx cy], image width x height (defines the field of view
  // for both observation kinds), range and nearest depth.
  Eigen::Vector4d intrinsics = Eigen::Vector4d(460.0, 460.0, 320.0, 240.0);
  int image_width = 640;
  int image_height = 480;
  double max_range = 8.0;
  double min_depth = 0.3;
  Eigen::Vector3d camera_translation = Eigen::Vector3d(0.05, 0.0, 0.0);  // in body

  // Front end: at most this many observations per keyframe, spread over an
  // image grid of cells, features tracked from the previous keyframe first (each
  // survives with `track_survival`), new ones at random.
  int max_observations_per_keyframe = 50;
  int grid_cols = 8;
  int grid_rows = 6;
  double track_survival = 0.7;
  double min_landmark_baseline = 0.3;  // metres between observing keyframes

  // Noise (one sigma).
  double sigma_odometry_translation = 0.01;   // m per keyframe
  double sigma_odometry_yaw = 0.0035;         // rad per keyframe (0.2 deg)
  double sigma_odometry_roll_pitch = 0.001;   // rad per keyframe
  double sigma_pixel = 1.0;                   // px
  double sigma_disparity = 0.5;               // px
  double stereo_baseline = 0.11;              // m
};

// A full-height wall (or part of one, between doors) on the floor plan.
struct VioWall {
  Eigen::Vector2d a, b;
};

// The walls of the floor plan of `options` (seeded: door positions are random).
Status VioFloorPlan(const VioOptions& options, std::vector<VioWall>* walls);

// Generates the data set; `ground_truth` may be null. Errors name the option that is
// out of range (or a walk that could not be generated).
Status GenerateVio(const VioOptions& options, PoseGraph* noisy,
                   PoseGraph* ground_truth = nullptr);

// Several people walking the same floor at once (multi-device maps): the floor plan and
// landmarks of `options`; walker w's route (from room w·rooms/walkers), head motion,
// front end and noise from streams of its own (walker 0's are GenerateVio's, bit for
// bit). Device w's graph is its walk as GenerateVio writes one, moved rigidly into its
// own frame (its keyframe 0 the identity; landmark ids after its keyframes, as there).
// The walkers see the same physical landmarks but each has its own landmark variables
// (a device's front end does not know the others' tracks); what ties them is place
// recognition, as collaborative VIO systems do it: a relative-pose edge (EDGE_SE3:QUAT,
// the true relative pose with isotropic noise of the sigmas below, exactly the
// Gaussian its information states) between keyframe j of walker b and the nearest
// keyframe of an earlier-numbered walker a within place_radius whose heading is within
// place_max_angle_rad, at most one per place_min_spacing of b's keyframes, walker pairs
// in order (a < b). `ground_truth` may be null: the same graphs with the true values;
// `starts` may be null: each walker's true keyframe 0 on the floor ([x y z qx qy qz qw],
// the motion from its device's frame to the floor's).
struct VioWalkersOptions {
  int walkers = 2;                     // [1, 64]
  double place_radius = 1.0;           // metres between the true positions
  double place_max_angle_rad = 0.5;    // between the headings (body x axes)
  int place_min_spacing = 25;          // keyframes of the later walker between matches
  double sigma_place_translation = 0.05;  // m
  double sigma_place_rotation = 0.01;     // rad
};
Status GenerateVioWalkers(const VioOptions& options, const VioWalkersOptions& walkers,
                          MultiDeviceGraph* noisy, MultiDeviceGraph* ground_truth = nullptr,
                          std::vector<Eigen::VectorXd>* starts = nullptr);

// The sensor_offset observation edges carry: [x y z qx qy qz qw].
Eigen::VectorXd VioCameraOffset(const VioOptions& options);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_VIO_GENERATOR_H_
