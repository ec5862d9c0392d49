#include "apps/map_bench.h"

#include <algorithm>
#include <cstdio>
#include <iostream>

#include "apps/experiment_flags.h"
#include "apps/output_file.h"
#include "apps/progress.h"
#include "apps/tool.h"
#include "datasets/g2o_io.h"
#include "datasets/multi_device.h"
#include "estimator/joint_ground_truth.h"
#include "offload/configuration.h"
#include "offload/map_experiment.h"

DECLARE_string(runtime);  // experiment_flags.cc

namespace csslam {

namespace {

using Json = nlohmann::ordered_json;

// A device's errors and counters, as a run's (RunJson) plus its id.
Json DeviceJson(int device, const std::string& config, const RunMetrics& metrics) {
  Json json = RunJson(config, metrics, LoadedDataset());
  json.erase("config");
  Json entry;
  entry["device_id"] = device;
  for (auto& [key, value] : json.items()) entry[key] = value;
  return entry;
}

}  // namespace

void CheckMapBenchFlags(int devices, const std::vector<std::string>& configs,
                        FlagChecks* checks) {
  checks->Int("devices", devices, 1, 64);
  for (const std::string& name : configs) {
    Configuration configuration;
    if (!ParseConfiguration(name, &configuration).ok()) continue;  // reported already
    checks->Require(configuration.uses_server && !configuration.early_loop_closure,
                    "--devices: " + name +
                        " cannot run on a shared map (a server without +lc is needed)");
  }
  checks->Require(FLAGS_runtime == "simulated", "--devices runs the simulated runtime only")
      .Require(FLAGS_trajectory_dir.empty() && FLAGS_ground_truth.empty(),
               "--devices takes no --trajectory_dir or --ground_truth");
}

int RunMapBench(int devices, const std::vector<std::string>& configs,
                const ExperimentOptions& options) {
  PoseGraph graph;
  G2oReadOptions read_options;
  read_options.repair_information = FLAGS_repair_information;
  Status status = ReadG2o(FLAGS_dataset, read_options, &graph);
  if (!status.ok()) return Fail(status.message(), kExitFailure);
  MultiDeviceGraph split;
  status = SplitGraph(graph, devices, &split);
  if (!status.ok()) return Fail(status.message(), kExitFailure);
  if (FLAGS_max_steps > 0) {
    // Each device's first --max_steps steps, and the edges among them.
    const Key poses = static_cast<Key>(FLAGS_max_steps) * FLAGS_poses_per_step;
    for (PoseGraph& device : split.devices) {
      device = device.Prefix(static_cast<int>(std::min<Key>(poses, device.NumPoses())));
    }
    std::vector<InterDeviceEdge> kept;
    for (const InterDeviceEdge& edge : split.inter_device) {
      if (edge.from.key < poses && edge.to.key < poses) kept.push_back(edge);
    }
    split.inter_device = std::move(kept);
  }
  std::cerr << FLAGS_dataset << ": " << graph.NumPoses() << " poses cut into " << devices
            << " devices, " << split.inter_device.size()
            << " inter-device edges; computing the joint reference...\n";
  PseudoGroundTruthOptions truth_options;
  truth_options.poses_per_step = FLAGS_poses_per_step;
  std::vector<PseudoGroundTruth> truth;
  status = ComputeJointGroundTruth(split, truth_options, &truth);
  if (!status.ok()) return Fail(status.message(), kExitFailure);
  std::cerr << "joint reference: " << truth.front().compute_time_s << " s\n";

  LoadedDataset dataset;
  dataset.graph = graph;
  Json json = ExperimentJson(FLAGS_dataset, dataset, {});
  json.erase("steps");
  json["devices"] = devices;
  json["inter_device_edges"] = split.inter_device.size();
  std::printf("%s, %d poses in %d devices, W=%d, %d poses/step, %.3f s/step, lag %.3f s, "
              "server time %s\n",
              FLAGS_dataset.c_str(), graph.NumPoses(), devices, FLAGS_separator_size,
              FLAGS_poses_per_step, FLAGS_step_period_s, FLAGS_comm_lag_s,
              FLAGS_server_time.c_str());
  std::printf("\n%-16s %6s %12s %12s %12s %12s %9s %9s\n", "configuration", "device",
              "together(m)", "alone(m)", "together(r)", "alone(r)", "rejected", "alone.rej");
  for (const std::string& name : configs) {
    Configuration configuration;
    status = ParseConfiguration(name, &configuration);
    if (!status.ok()) return Fail(status.message(), kExitUsage);
    int total = 0;
    for (const PseudoGroundTruth& t : truth) {
      total = std::max(total, static_cast<int>(t.new_pose_values.size()));
    }
    Progress progress("  " + name, total, FLAGS_progress, FLAGS_progress_period_s);
    MapExperimentResult result;
    status = RunMapExperiment(split, truth, configuration, options, FLAGS_poses_per_step,
                              /*alone=*/true, [&](int step, int) { progress.Update(step + 1); },
                              &result);
    progress.Finish();
    if (!status.ok()) return Fail(status.message(), kExitFailure);
    Json run;
    run["config"] = name;
    run["server_time_s"] = {{"mean", result.server_time_s.mean},
                            {"max", result.server_time_s.max}};
    run["server_cycle_wall_s"] = {{"mean", result.server_measured_s.mean},
                                  {"max", result.server_measured_s.max}};
    run["server_cycles"] = result.map.server_times_s.size();
    run["ties"] = result.map.ties;
    run["inter_device_edges_entered"] = result.map.inter_device_edges;
    run["summary_failures"] = result.map.summary_failures;
    run["devices"] = Json::array();
    for (int d = 0; d < devices; ++d) {
      const RunMetrics& together = result.together[d];
      const RunMetrics& alone = result.alone[d];
      std::printf("%-16s %6d %12.4f %12.4f %12.5f %12.5f %9d %9d\n", name.c_str(), d,
                  together.translation_error_m.mean, alone.translation_error_m.mean,
                  together.rotation_error_rad.mean, alone.rotation_error_rad.mean,
                  together.summaries_rejected, alone.summaries_rejected);
      Json entry = DeviceJson(d, name, together);
      entry["alone"] = DeviceJson(d, name, alone);
      entry["alone"].erase("device_id");
      run["devices"].push_back(std::move(entry));
    }
    std::printf("%-16s server cycle %.4f s mean, %.4f s max (wall %.4f s mean), %zu cycles, "
                "%d ties\n",
                name.c_str(), result.server_time_s.mean, result.server_time_s.max,
                result.server_measured_s.mean, result.map.server_times_s.size(),
                result.map.ties);
    std::fflush(stdout);
    json["runs"].push_back(std::move(run));
  }
  if (!FLAGS_output_json.empty()) {
    status = WriteJsonFile(FLAGS_output_json, json);
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  }
  return kExitSuccess;
}

}  // namespace csslam
