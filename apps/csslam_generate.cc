// Writes a synthetic pose graph as a g2o file (and optionally its ground truth).
//   csslam_generate --kind=manhattan --poses=3500 --seed=1 --output=m3500.g2o
//   csslam_generate --kind=vio --seed=1 --output=vio.g2o   (3000 keyframes, landmarks)

#include <cstdint>
#include <iostream>
#include <string>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "datasets/vio_generator.h"

DEFINE_string(kind, "manhattan",
              "manhattan (2D pose graph), grid3d (3D pose graph) or vio (a headset walking "
              "a 50 m x 70 m floor of 4 x 5 rooms: VIO odometry between keyframes and "
              "landmark observations, loops closed by re-observed landmarks)");
DEFINE_int32(poses, 1000, "number of poses (keyframes for vio, default 3000 there), "
             "at least 2");
DEFINE_string(observation, "point",
              "vio: landmark observations as 3D points in the camera "
              "(point: EDGE_SE3_TRACKXYZ, stereo-like noise) or as pixels (pixel: "
              "EDGE_SE3_XYZ_PIXEL, 1 px noise)");
DEFINE_int32(observations_per_keyframe, 50,
             "vio: at most this many landmark observations per keyframe, at least 1");
DEFINE_int32(grid_size, 0,
             "manhattan and grid3d: cells per side of the world (0: the generator's "
             "default); a larger world at the same density needs side ~ sqrt(poses)");
DEFINE_uint64(seed, 1, "random seed; the same seed gives the same file");
DEFINE_string(output, "", "g2o file to write (noisy graph, odometry-composed vertices)");
DEFINE_string(ground_truth_output, "",
              "optional g2o file for the same edges with the true vertex values");

namespace {

// Exit codes: 0 success, 1 a file could not be written, 2 bad usage.
constexpr int kExitWriteError = 1;
constexpr int kExitUsage = 2;

int UsageError(const std::string& message) {
  std::cerr << "csslam_generate: " << message << "\n";
  return kExitUsage;
}

bool Write(const csslam::PoseGraph& graph, const std::string& path) {
  const csslam::Status status = csslam::WriteG2o(graph, path);
  if (!status.ok()) std::cerr << "csslam_generate: " << status.message() << "\n";
  return status.ok();
}

}  // namespace

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "writes a synthetic pose graph as g2o\n"
      "  csslam_generate --kind=manhattan|grid3d|vio --poses=N --seed=S --output=FILE "
      "[--ground_truth_output=FILE] [--observation=point|pixel]");
  google::ParseCommandLineFlags(&argc, &argv, /*remove_flags=*/true);
  google::InitGoogleLogging(argv[0]);

  if (argc > 1) return UsageError(std::string("unexpected argument '") + argv[1] + "'");
  if (FLAGS_output.empty()) return UsageError("--output is required");
  if (FLAGS_grid_size != 0 && FLAGS_grid_size < 2) {
    return UsageError("--grid_size must be at least 2 (or 0), got " +
                      std::to_string(FLAGS_grid_size));
  }
  if (FLAGS_poses < 2) {
    return UsageError("--poses must be at least 2, got " + std::to_string(FLAGS_poses));
  }

  csslam::PoseGraph graph, truth;
  if (FLAGS_kind == "manhattan") {
    csslam::ManhattanOptions options;
    options.poses = FLAGS_poses;
    options.seed = FLAGS_seed;
    if (FLAGS_grid_size != 0) options.grid_size = FLAGS_grid_size;
    graph = csslam::GenerateManhattan(options, &truth);
  } else if (FLAGS_kind == "grid3d") {
    csslam::Grid3dOptions options;
    options.poses = FLAGS_poses;
    options.seed = FLAGS_seed;
    if (FLAGS_grid_size != 0) options.grid_size = FLAGS_grid_size;
    graph = csslam::GenerateGrid3d(options, &truth);
  } else if (FLAGS_kind == "vio") {
    csslam::VioOptions options;
    if (!gflags::GetCommandLineFlagInfoOrDie("poses").is_default) {
      options.num_keyframes = FLAGS_poses;
    }
    options.seed = FLAGS_seed;
    if (FLAGS_observation == "point") {
      options.observation = csslam::VioOptions::Observation::kPoint;
    } else if (FLAGS_observation == "pixel") {
      options.observation = csslam::VioOptions::Observation::kPixel;
    } else {
      return UsageError("unknown --observation '" + FLAGS_observation +
                        "' (expected point or pixel)");
    }
    options.max_observations_per_keyframe = FLAGS_observations_per_keyframe;
    const csslam::Status status = csslam::GenerateVio(options, &graph, &truth);
    if (!status.ok()) return UsageError(status.message());
  } else {
    return UsageError("unknown kind '" + FLAGS_kind +
                      "' (expected manhattan, grid3d or vio)");
  }

  if (!Write(graph, FLAGS_output)) return kExitWriteError;
  if (!FLAGS_ground_truth_output.empty() &&
      !Write(truth, FLAGS_ground_truth_output)) {
    return kExitWriteError;
  }
  return 0;
}
