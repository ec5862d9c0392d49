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
DEFINE_string(split, "",
              "with --devices=K: read the devices' data from PREFIX.device0.g2o ... "
              "PREFIX.device{K-1}.g2o and PREFIX.inter_device.txt (csslam_generate "
              "--kind=split --output=PREFIX) instead of cutting --dataset");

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
    checks->Require(configuration.uses_server,
                    "--devices: " + name + " cannot run on a shared map (it uses no server)");
  }
  if (!FLAGS_split.empty()) {
    for (int d = 0; d < devices; ++d) {
      checks->InputFile("split", FLAGS_split + ".device" + std::to_string(d) + ".g2o");
    }
    checks->InputFile("split", FLAGS_split + ".inter_device.txt");
  }
  checks->Require(FLAGS_runtime == "simulated", "--devices runs the simulated runtime only")
      .Require(FLAGS_trajectory_dir.empty() && FLAGS_ground_truth.empty(),
               "--devices takes no --trajectory_dir or --ground_truth");
}

int RunMapBench(int devices, const std::vector<std::string>& configs,
                const ExperimentOptions& options) {
  G2oReadOptions read_options;
  read_options.repair_information = FLAGS_repair_information;
  PoseGraph graph;  // the whole graph (without --split: the one cut)
  MultiDeviceGraph split;
  Status status;
  if (FLAGS_split.empty()) {
    status = ReadG2o(FLAGS_dataset, read_options, &graph);
    if (!status.ok()) return Fail(status.message(), kExitFailure);
    status = SplitGraph(graph, devices, &split);
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  } else {
    status = ReadSplitFiles(FLAGS_split, devices, read_options, &split);
    if (!status.ok()) return Fail("--split: " + status.message(), kExitFailure);
    for (const PoseGraph& device : split.devices) {
      for (const auto& [key, vertex] : device.vertices) {
        graph.vertices.emplace(static_cast<Key>(graph.vertices.size()), vertex);
      }
    }
  }
  const std::string source = FLAGS_split.empty() ? FLAGS_dataset : FLAGS_split;
  if (FLAGS_max_steps > 0) {
    // Each device's first --max_steps steps, and the edges among them.
    KeepFirstPoses(static_cast<Key>(FLAGS_max_steps) * FLAGS_poses_per_step, &split);
  }
  std::cerr << source << ": " << graph.NumPoses() << " poses in " << devices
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
  Json json = ExperimentJson(source, dataset, {});
  json.erase("steps");
  json["devices"] = devices;
  json["inter_device_edges"] = split.inter_device.size();
  std::printf("%s, %d poses in %d devices, W=%d, %d poses/step, %.3f s/step, lag %.3f s, "
              "server time %s\n",
              source.c_str(), graph.NumPoses(), devices, FLAGS_separator_size,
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
    run["server_solve_wall_s"] = {{"mean", result.server_solve_s.mean},
                                  {"max", result.server_solve_s.max}};
    run["server_summaries_wall_s"] = {{"mean", result.server_summary_s.mean},
                                      {"max", result.server_summary_s.max}};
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
    std::printf("%-16s server cycle %.4f s mean, %.4f s max (wall %.4f s mean: solve %.4f, "
                "summaries %.4f), %zu cycles, %d ties\n",
                name.c_str(), result.server_time_s.mean, result.server_time_s.max,
                result.server_measured_s.mean, result.server_solve_s.mean,
                result.server_summary_s.mean, result.map.server_times_s.size(),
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
