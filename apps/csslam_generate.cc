// Writes a synthetic pose graph as a g2o file (and optionally its ground truth).
//   csslam_generate --kind=manhattan --poses=3500 --seed=1 --output=m3500.g2o
//   csslam_generate --kind=vio --seed=1 --output=vio.g2o   (3000 keyframes, landmarks)
//   csslam_generate --kind=vio --devices=2 --poses=600 --output=walk2
//     (walk2.device0.g2o, walk2.device1.g2o, walk2.inter_device.txt: two walkers)
//   csslam_generate --kind=split --devices=2 --dataset=m.g2o --output=m2
//     (m2.device0.g2o, m2.device1.g2o and m2.inter_device.txt: one graph cut into devices)

#include <cstdint>
#include <iostream>
#include <string>

#include <gflags/gflags.h>

#include "apps/flag_checks.h"
#include "apps/output_file.h"
#include "apps/tool.h"
#include "datasets/g2o_io.h"
#include "datasets/multi_device.h"
#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "datasets/vio_generator.h"

DEFINE_string(kind, "manhattan",
              "manhattan (2D pose graph), grid3d (3D pose graph) or vio (a headset walking "
              "a 50 m x 70 m floor of 4 x 5 rooms: VIO odometry between keyframes and "
              "landmark observations, loops closed by re-observed landmarks) or split (a "
              "pose graph --dataset cut into --devices consecutive segments, each "
              "re-anchored at its first pose, as multi-robot benchmarks build them)");
DEFINE_int32(devices, 2,
             "split: the number of devices (segments), at least 1; vio: K walkers on the "
             "same floor (1-64), written as split writes devices (--output and "
             "--ground_truth_output are then prefixes), tied by place-recognition edges");
DEFINE_string(dataset, "", "split: the pose graph (g2o) to cut");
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
DEFINE_string(output, "",
              "g2o file to write (noisy graph, odometry-composed vertices); split: the "
              "prefix P of the files written, P.device0.g2o ... P.device{K-1}.g2o (each "
              "device's graph, ids from 0) and P.inter_device.txt (the edges between "
              "devices: g2o EDGE lines with device-qualified ids DEVICE:ID)");
DEFINE_string(ground_truth_output, "",
              "optional g2o file for the same edges with the true vertex values");

namespace {

using csslam::kExitUsage;

int UsageError(const std::string& message) { return csslam::Fail(message, kExitUsage); }

bool Given(const char* flag) { return !gflags::GetCommandLineFlagInfoOrDie(flag).is_default; }

// Writes `graph` through the output helper and says what was written.
bool Write(const csslam::PoseGraph& graph, const std::string& path, const char* what) {
  const csslam::Status status = csslam::WriteOutputFile(path, csslam::G2oToString(graph));
  if (!status.ok()) {
    csslam::Fail(status.message(), csslam::kExitFailure);
    return false;
  }
  std::cout << "csslam_generate: wrote " << path << " (" << what << "): " << graph.NumPoses()
            << " poses, " << graph.edges.size() << " edges, " << graph.NumLandmarks()
            << " landmarks\n";
  return true;
}

// The files of a multi-device data set: PREFIX.device<d>.g2o and, unless `inter` is
// false, PREFIX.inter_device.txt. Checks the paths first.
int WriteDevices(const csslam::MultiDeviceGraph& split, const std::string& prefix,
                 const std::string& what, bool inter = true) {
  csslam::FlagChecks checks;
  std::vector<std::string> paths;
  for (size_t d = 0; d < split.devices.size(); ++d) {
    paths.push_back(prefix + ".device" + std::to_string(d) + ".g2o");
    checks.OutputFile("output", paths.back());
  }
  const std::string inter_path = prefix + ".inter_device.txt";
  if (inter) checks.OutputFile("output", inter_path);
  if (!checks.ok()) return checks.Report();
  for (size_t d = 0; d < split.devices.size(); ++d) {
    const std::string label = what + " of device " + std::to_string(d);
    if (!Write(split.devices[d], paths[d], label.c_str())) return csslam::kExitFailure;
  }
  if (!inter) return csslam::kExitSuccess;
  const csslam::Status status =
      csslam::WriteOutputFile(inter_path, csslam::InterDeviceEdgesToString(split.inter_device));
  if (!status.ok()) return csslam::Fail(status.message(), csslam::kExitFailure);
  std::cout << "csslam_generate: wrote " << inter_path << " (inter-device edges): "
            << split.inter_device.size() << " edges\n";
  return csslam::kExitSuccess;
}

// --kind=split: the devices' files and the inter-device edges.
int Split() {
  csslam::FlagChecks checks;
  checks.Require(!FLAGS_output.empty(), "--output is required")
      .Require(!FLAGS_dataset.empty(), "--kind=split needs --dataset")
      .Int("devices", FLAGS_devices, 1, 1000)
      .InputFile("dataset", FLAGS_dataset)
      .Require(!Given("poses") && !Given("seed") && !Given("grid_size") &&
                   !Given("observation") && !Given("observations_per_keyframe") &&
                   !Given("ground_truth_output"),
               "--kind=split takes --devices, --dataset and --output only");
  if (!checks.ok()) return checks.Report();
  csslam::PoseGraph graph;
  csslam::Status status = csslam::ReadG2o(FLAGS_dataset, csslam::G2oReadOptions(), &graph);
  if (!status.ok()) return csslam::Fail(status.message(), csslam::kExitFailure);
  csslam::MultiDeviceGraph split;
  status = csslam::SplitGraph(graph, FLAGS_devices, &split);
  if (!status.ok()) return csslam::Fail(status.message(), csslam::kExitFailure);
  return WriteDevices(split, FLAGS_output, "graph");
}

// --kind=vio --devices=K: K walkers on one floor, each device's graph in its own frame,
// and the place-recognition edges between them.
int VioWalkers(const csslam::VioOptions& options) {
  csslam::FlagChecks checks;
  checks.Int("devices", FLAGS_devices, 1, 64);
  if (!checks.ok()) return checks.Report();
  csslam::VioWalkersOptions walkers;
  walkers.walkers = FLAGS_devices;
  csslam::MultiDeviceGraph noisy, truth;
  const csslam::Status status = csslam::GenerateVioWalkers(options, walkers, &noisy, &truth);
  if (!status.ok()) return UsageError(status.message());
  const int code = WriteDevices(noisy, FLAGS_output, "noisy graph");
  if (code != csslam::kExitSuccess || FLAGS_ground_truth_output.empty()) return code;
  return WriteDevices(truth, FLAGS_ground_truth_output, "true poses", /*inter=*/false);
}

}  // namespace

int main(int argc, char** argv) {
  const int code = csslam::InitTool(
      "csslam_generate",
      "writes a synthetic pose graph as g2o.\n"
      "  csslam_generate --kind=manhattan|grid3d|vio --poses=N --seed=S --output=FILE "
      "[--ground_truth_output=FILE] [--observation=point|pixel]\n"
      "  csslam_generate --kind=vio --devices=K --poses=N --output=PREFIX  (K walkers)\n"
      "  csslam_generate --kind=split --devices=K --dataset=FILE --output=PREFIX",
      &argc, &argv);
  if (code >= 0) return code;

  if (FLAGS_kind == "split") return Split();
  csslam::FlagChecks checks;
  checks.OneOf("kind", FLAGS_kind, {"manhattan", "grid3d", "vio", "split"})
      .Require(!Given("dataset"), "--dataset applies to --kind=split only")
      .Require(!Given("devices") || FLAGS_kind == "vio",
               "--devices applies to --kind=split and vio only")
      .Require(!FLAGS_output.empty(), "--output is required")
      .Int("poses", FLAGS_poses, 2, 10000000)
      .OutputFile("output", FLAGS_output)
      .OutputFile("ground_truth_output", FLAGS_ground_truth_output);
  const bool vio = FLAGS_kind == "vio";
  if (vio) {
    checks.Require(!Given("grid_size"), "--grid_size applies to --kind=manhattan and grid3d only")
        .OneOf("observation", FLAGS_observation, {"point", "pixel"})
        .Int("observations_per_keyframe", FLAGS_observations_per_keyframe, 1, 10000);
  } else {
    checks.Require(!Given("observation") && !Given("observations_per_keyframe"),
                   "--observation and --observations_per_keyframe apply to --kind=vio only")
        .Require(FLAGS_grid_size == 0 || (FLAGS_grid_size >= 2 && FLAGS_grid_size <= 100000),
                 "--grid_size must be 0 or in [2, 100000], got " +
                     std::to_string(FLAGS_grid_size));
  }
  if (!checks.ok()) return checks.Report();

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
  } else {
    csslam::VioOptions options;
    if (Given("poses")) options.num_keyframes = FLAGS_poses;
    options.seed = FLAGS_seed;
    options.observation = FLAGS_observation == "pixel"
                              ? csslam::VioOptions::Observation::kPixel
                              : csslam::VioOptions::Observation::kPoint;
    options.max_observations_per_keyframe = FLAGS_observations_per_keyframe;
    if (Given("devices")) return VioWalkers(options);
    const csslam::Status status = csslam::GenerateVio(options, &graph, &truth);
    if (!status.ok()) return UsageError(status.message());
  }

  if (!Write(graph, FLAGS_output, "noisy graph")) return csslam::kExitFailure;
  if (!FLAGS_ground_truth_output.empty() &&
      !Write(truth, FLAGS_ground_truth_output, "true poses")) {
    return csslam::kExitFailure;
  }
  return csslam::kExitSuccess;
}
