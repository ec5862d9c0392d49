#ifndef CSSLAM_APPS_EXPERIMENT_IO_H_
#define CSSLAM_APPS_EXPERIMENT_IO_H_

#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "datasets/pose_graph.h"
#include "base/status.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/metrics.h"
#include "offload/simulation.h"

namespace csslam {

// Loading, step cutting and pseudo ground truth shared by csslam_run and csslam_bench.
struct LoadedDataset {
  PoseGraph graph;
  std::vector<Step> steps;
  PseudoGroundTruth ground_truth;
  // The true poses (--ground_truth=FILE, e.g. csslam_generate --ground_truth_output);
  // empty without one.
  std::map<Key, Eigen::VectorXd> true_poses;
};

// Reads the true poses of `dataset`'s graph from the g2o file `path` (its vertices; the
// edges are not used): every pose of the graph, of the same type.
Status LoadTruePoses(const std::string& path, LoadedDataset* dataset);

// Each step's newest pose, the device's answer against the true pose (translation m,
// rotation rad); empty without true poses.
struct TrueErrors {
  Statistic translation_m;
  Statistic rotation_rad;
  std::vector<double> per_step_translation_m;
  std::vector<double> per_step_rotation_rad;
};
TrueErrors ComputeTrueErrors(const LoadedDataset& dataset, const RunMetrics& metrics);
Status LoadDataset(const std::string& path, int poses_per_step, int max_steps,
                   bool repair_information, const std::string& cache_dir,
                   LoadedDataset* dataset);

// `--server_time` into `simulation`: "measured", "fixed:SECONDS", or "trace:FILE" (a
// network run's clock, offload/server_time_trace.h).
Status ParseServerTime(const std::string& text, SimulationOptions* simulation);

// The default pseudo-ground-truth cache: $XDG_CACHE_HOME/csslam or ~/.cache/csslam.
std::string DefaultCacheDir();

// The JSON contract of csslam_run, csslam_bench and csslam_device
// (docs/output_contract.md): dataset, poses, steps, every flag the tool defines (its
// own, not gflags' or glog's, with their types) under "settings", and the runs.
nlohmann::ordered_json ExperimentJson(
    const std::string& dataset_path, const LoadedDataset& dataset,
    const std::vector<std::pair<std::string, const RunMetrics*>>& runs);

// One entry of the JSON contract's "runs" array; with true poses, the errors against
// them too.
nlohmann::ordered_json RunJson(const std::string& config, const RunMetrics& metrics,
                               const LoadedDataset& dataset);

// Per-step CSV of the newest pose (device vs pseudo ground truth), and TUM
// trajectories on the stream's clock (PoseTimes): the device's answers and their
// pseudo ground truth (each step's newest pose), the server's final estimate and the
// final batch optimum of every pose (CONFIG_ground_truth_map.tum), so that the files
// pair 1:1 on identical timestamps.
Status WriteTrajectories(const std::string& dir, const std::string& config,
                         const LoadedDataset& dataset, double step_period_s,
                         const RunMetrics& metrics,
                         const std::map<Key, Eigen::VectorXd>& server_estimate);

// For each snapshot step K: CONFIG_snapshot_K_device.csv (the device's window) and
// CONFIG_snapshot_K_server.csv (the server's estimate), lines "key,x,y,z".
Status WriteSnapshots(const std::string& dir, const std::string& config, VariableType type,
                      const SimulationResult& result);

}  // namespace csslam

#endif  // CSSLAM_APPS_EXPERIMENT_IO_H_
