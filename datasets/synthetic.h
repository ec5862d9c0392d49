#ifndef CSSLAM_DATASETS_SYNTHETIC_H_
#define CSSLAM_DATASETS_SYNTHETIC_H_

#include <cstdint>

#include "datasets/pose_graph.h"

namespace csslam {

// Common to both generators:
//  - Deterministic for a seed, bit for bit across platforms (std::mt19937_64 with a
//    hand-written Box-Muller; no implementation-defined std:: distributions).
//  - Vertex ids 0..poses-1 in time order; true pose 0 is the identity.
//  - Edges in time order: for each pose i >= 1, the odometry edge i-1 -> i, then its
//    loop closures j -> i (j < i - 1) to earlier poses at the same cell, candidates
//    tried oldest first, each accepted with `loop_closure_probability`, at most
//    `max_loop_closures_per_pose` per pose.
//  - A measurement is Between(true_from, true_to) ⊕ n, with n a small random pose:
//    translation ~ N(0, sigma_translation² I) and rotation ~ N(0, sigma_rotation² I)
//    (SE(2): the angle; SE(3): a rotation vector). The information is the matching
//    diagonal, translation first: 1/sigma_translation², then 1/sigma_rotation².
//  - No FIX lines (like the public g2o files); consumers anchor pose 0.

// A 2D Manhattan-world pose graph in the spirit of Olson's M3500: a robot moving on
// a grid, turning at random, with odometry between consecutive poses and loop
// closures to earlier poses at the same grid cell. The robot starts at cell (0, 0)
// heading +x; true positions are step_length * (cx, cy) with cx, cy in
// [0, grid_size), headings multiples of pi/2. At a border it turns left or right
// (whichever stays inside, at random if both do), so it never leaves the grid.
struct ManhattanOptions {
  int poses = 1000;                   // >= 1
  std::uint64_t seed = 1;
  double step_length = 1.0;           // metres between consecutive poses, > 0
  int grid_size = 20;                 // the world is grid_size x grid_size cells, >= 2
  double turn_probability = 0.3;      // chance to turn (left or right) at each pose
  double sigma_translation = 0.05;    // odometry and loop-closure noise (m), > 0
  double sigma_rotation = 0.01;       // (rad), > 0
  double loop_closure_probability = 0.5;  // per earlier pose found at the same cell
  int max_loop_closures_per_pose = 2;
};

// A 3D grid pose graph: a robot visiting the cells of a grid_size³ lattice in a
// serpentine order (x fastest, then y, then z, each reversing at its end), with
// odometry and loop closures to earlier visits of the same cell. Passes alternate
// forward and backward along the serpentine so that every step moves to an adjacent
// cell. True positions are spacing * (cx, cy, cz).
struct Grid3dOptions {
  int poses = 500;                    // >= 1
  std::uint64_t seed = 1;
  double spacing = 1.0;               // metres between lattice cells, > 0
  int grid_size = 5;                  // >= 2
  double sigma_translation = 0.05;    // (m), > 0
  double sigma_rotation = 0.01;       // per rotation-vector axis (rad), > 0
  double loop_closure_probability = 0.5;
  int max_loop_closures_per_pose = 2;
  // True orientations: a yaw facing the last horizontal direction of motion (kept
  // through vertical steps) when true, else the identity.
  bool yaw_follows_motion = true;
};

// Each returns the noisy graph with VERTEX values composed from its noisy odometry
// (as public g2o files carry them); `ground_truth`, if not null, receives the same
// graph with the true poses as values.
PoseGraph GenerateManhattan(const ManhattanOptions& options,
                            PoseGraph* ground_truth = nullptr);
PoseGraph GenerateGrid3d(const Grid3dOptions& options,
                         PoseGraph* ground_truth = nullptr);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_SYNTHETIC_H_
