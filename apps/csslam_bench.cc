// csslam_bench: several configurations on one dataset, the paper's table beside ours,
// separator-size and link-lag sweeps, JSON/CSV outputs and plots.

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/experiment_io.h"
#include "apps/leftover_arguments.h"
#include "apps/paper_reference.h"
#include "datasets/g2o_io.h"
#include "offload/experiment.h"
#include "offload/perf_report.h"

DEFINE_string(dataset, CSSLAM_DATA_DIR "/manhattan.g2o", "g2o pose graph to replay");
DEFINE_string(configs,
              "fixed-lag,baseline,temporal,spatial,temporal+s,temporal+lc,temporal+s+lc,"
              "spatial+s+lc",
              "comma-separated configurations");
DEFINE_int32(separator_size, 300, "W: separators per summary and the device window");
DEFINE_int32(poses_per_step, 10, "poses arriving per step");
DEFINE_double(step_period_s, 0.02, "time between steps (s)");
DEFINE_double(comm_lag_s, 0.01, "link lag each way (s)");
DEFINE_string(server_time, "measured",
              "measured, fixed:SECONDS, or trace:FILE (as csslam_run's --server_time)");
DEFINE_int32(max_steps, 0, "replay only this many steps (0: all)");
DEFINE_int32(device_iterations, 10, "device iterations per step");
DEFINE_double(device_prior_floor, csslam::DeviceOptions().summary_prior_floor,
              "floor of a summary prior's eigenvalues, scaled to a unit diagonal, on "
              "the directions with information (0: as sent)");
DEFINE_int32(server_iterations, 20, "server iterations per cycle");
DEFINE_string(sweep_separator_sizes, "",
              "comma-separated W values: error against separator size for the sweep "
              "configurations");
DEFINE_string(sweep_comm_lag_s, "", "comma-separated lags (s): error against link lag");
DEFINE_string(sweep_configs, "temporal,temporal+lc,temporal+s+lc",
              "configurations of the sweeps");
DEFINE_string(output_json, "", "write the table's runs here (JSON contract)");
DEFINE_string(output_csv, "", "write the table here as CSV");
DEFINE_string(plot_dir, "",
              "write per-step trajectories, sweep CSVs and (with python3-matplotlib) PNG "
              "plots here");
DEFINE_string(snapshot_steps, "120,240,349",
              "steps at which the device window and server map are saved for the map plot "
              "(with --plot_dir)");
DEFINE_string(cache_dir, "", "pseudo-ground-truth cache (default ~/.cache/csslam)");
DEFINE_bool(perf, false,
            "cost report instead of the table: device solve time per step (median, p99), "
            "server wall time per cycle (mean, p99, max) and device estimator bytes, the "
            "whole-window device solve and the condensed one side by side, medians over "
            "--perf_repeats runs (no pseudo ground truth)");
DEFINE_int32(perf_repeats, 3, "--perf: runs per configuration and variant");
DEFINE_string(perf_configs, "temporal,temporal+s+lc", "--perf: configurations");
DEFINE_bool(perf_whole, true,
            "--perf: also run the whole-window device solve (the state before the "
            "condensed core), side by side");
DEFINE_string(perf_variants, "whole,condensed",
              "--perf: device variants run side by side: whole (the whole window solved "
              "every step: DeviceOptions::condense_core off), condensed (the live part "
              "with the summary's core condensed onto it, the default), "
              "condensed-recentered (condensed, and the core only recentered inside a "
              "step: InlineRelinearization::kRecenter)");

namespace csslam {
namespace {

std::vector<std::string> Split(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  for (std::string part; std::getline(in, part, ',');) {
    if (!part.empty()) parts.push_back(part);
  }
  return parts;
}

struct Row {
  std::string config;
  RunMetrics metrics;
};

Status RunOne(const LoadedDataset& dataset, const std::string& name,
              const ExperimentOptions& options, const std::string& label, RunMetrics* metrics,
              SimulationResult* result) {
  Configuration configuration;
  Status status = ParseConfiguration(name, &configuration);
  if (!status.ok()) return status;
  const auto progress = [&](int step, int total) {
    if (step % 10 == 9 || step + 1 == total) {
      std::fprintf(stderr, "\r  %-28s step %d/%d", label.c_str(), step + 1, total);
    }
  };
  status = RunExperiment(dataset.graph.pose_type(), dataset.steps, dataset.ground_truth,
                         configuration, options, progress, metrics, result);
  std::fprintf(stderr, "\n");
  return status;
}

void PrintTable(const std::vector<Row>& rows, PaperTable table) {
  const bool show_paper = table != PaperTable::kNone;
  std::printf("\n%-16s %10s %10s %10s %10s %8s", "configuration", "transl(m)", "rot(rad)",
              "server(s)", "#float", "rejected");
  if (show_paper) std::printf("   | paper: %8s %8s %7s %7s", "transl", "rot", "server", "#float");
  std::printf("\n");
  for (const Row& row : rows) {
    const RunMetrics& m = row.metrics;
    std::printf("%-16s %10.4f %10.5f %10.4f %10.0f %8d", row.config.c_str(),
                m.translation_error_m.mean, m.rotation_error_rad.mean, m.server_time_s.mean,
                m.message_floats_mean, m.summaries_rejected);
    const PaperRow* paper = PaperReference(table, row.config);
    if (paper != nullptr && std::isnan(paper->translation_m)) {
      std::printf("   |        %8s %8s %7s %7s", "failed", "--", "--", "--");
    } else if (paper != nullptr) {
      std::printf("   |        %8.3f %8.4f %7.3f %7.0f", paper->translation_m,
                  paper->rotation_rad, paper->server_time_s, paper->message_floats);
    }
    std::printf("\n");
  }
}

// --perf: the cost of each configuration, before (whole-window device solve) and after
// (condensed core) side by side; the variants alternate within each repeat so that
// both see the same machine load.
int RunPerf() {
  PoseGraph graph;
  Status status = ReadG2o(FLAGS_dataset, G2oReadOptions(), &graph);
  if (!status.ok()) {
    std::cerr << "csslam_bench: " << status.message() << "\n";
    return 1;
  }
  std::vector<Step> steps = MakeSteps(graph, FLAGS_poses_per_step);
  if (FLAGS_max_steps > 0 && static_cast<int>(steps.size()) > FLAGS_max_steps) {
    steps.resize(FLAGS_max_steps);
  }
  PerfStreamOptions options;
  options.separator_size = FLAGS_separator_size;
  options.device.iterations_per_step = FLAGS_device_iterations;
  options.device.summary_prior_floor = FLAGS_device_prior_floor;
  options.server.max_iterations = FLAGS_server_iterations;
  options.simulation.step_period_s = FLAGS_step_period_s;
  options.simulation.comm_lag_s = FLAGS_comm_lag_s;
  status = ParseServerTime(FLAGS_server_time, &options.simulation);
  if (!status.ok()) {
    std::cerr << "csslam_bench: " << status.message() << "\n";
    return 2;
  }
  std::printf("%s, %d poses, %zu steps, W=%d, server time %s, %d repeats (medians over "
              "repeats; times in ms)\n",
              FLAGS_dataset.c_str(), graph.NumPoses(), steps.size(), FLAGS_separator_size,
              FLAGS_server_time.c_str(), FLAGS_perf_repeats);
  std::printf("%-16s %-16s %9s %9s %9s %9s %9s %9s %9s %9s %9s %9s %11s\n", "configuration",
              "device", "dev.med", "dev.p99", "dev.max", "srv.mean", "srv.p99", "srv.max",
              "apply.med", "apply.p99", "maint.med", "maint.p99", "dev.bytes");
  for (const std::string& name : Split(FLAGS_perf_configs)) {
    Configuration configuration;
    status = ParseConfiguration(name, &configuration);
    if (!status.ok()) {
      std::cerr << "csslam_bench: " << status.message() << "\n";
      return 2;
    }
    struct Variant {
      std::string name;
      bool condense_core;
      bool recenter;  // InlineRelinearization::kRecenter
    };
    std::vector<Variant> variants;
    for (const std::string& variant : Split(FLAGS_perf_variants)) {
      if (variant == "whole") {
        if (FLAGS_perf_whole) variants.push_back({variant, false, false});
      } else if (variant == "condensed") {
        variants.push_back({variant, true, false});
      } else if (variant == "condensed-recentered") {
        variants.push_back({variant, true, true});
      } else {
        std::cerr << "csslam_bench: unknown --perf_variants entry '" << variant << "'\n";
        return 2;
      }
    }
    // Per variant, per repeat: the figures of one run.
    std::vector<std::vector<std::vector<double>>> figures(variants.size());
    std::vector<std::int64_t> bytes(variants.size(), 0);
    for (int r = 0; r < FLAGS_perf_repeats; ++r) {
      for (size_t v = 0; v < variants.size(); ++v) {
        DeviceOptions& device = options.device;
        device = DeviceOptions();
        device.iterations_per_step = FLAGS_device_iterations;
        device.summary_prior_floor = FLAGS_device_prior_floor;
        device.condense_core = variants[v].condense_core;
        if (variants[v].recenter) {
          device.inline_relinearization = InlineRelinearization::kRecenter;
        }
        PerfStreamResult result;
        std::fprintf(stderr, "  %s %s run %d/%d\n", name.c_str(), variants[v].name.c_str(),
                     r + 1, FLAGS_perf_repeats);
        status = RunPerfStream(graph.pose_type(), steps, configuration, options, &result);
        if (!status.ok()) {
          std::cerr << "csslam_bench: " << status.message() << "\n";
          return 1;
        }
        figures[v].push_back({Quantile(result.device_solve_s, 0.5),
                              Quantile(result.device_solve_s, 0.99),
                              Quantile(result.device_solve_s, 1.0),
                              Mean(result.server_cycle_s),
                              Quantile(result.server_cycle_s, 0.99),
                              Quantile(result.server_cycle_s, 1.0),
                              Quantile(result.summary_apply_s, 0.5),
                              Quantile(result.summary_apply_s, 0.99),
                              Quantile(result.maintenance_s, 0.5),
                              Quantile(result.maintenance_s, 0.99)});
        bytes[v] = std::max(bytes[v], result.max_device_bytes);
      }
    }
    for (size_t v = 0; v < variants.size(); ++v) {
      std::printf("%-16s %-16s", name.c_str(), variants[v].name.c_str());
      for (size_t f = 0; f < figures[v].front().size(); ++f) {
        std::vector<double> over_repeats;
        for (const std::vector<double>& run : figures[v]) over_repeats.push_back(run[f]);
        std::printf(" %9.3f", 1e3 * Quantile(over_repeats, 0.5));
      }
      std::printf(" %11lld\n", static_cast<long long>(bytes[v]));
    }
  }
  return 0;
}

int Run() {
  {
    DeviceOptions device;
    device.summary_prior_floor = FLAGS_device_prior_floor;
    std::string error;
    if (!device.IsValid(&error)) {
      std::cerr << "csslam_bench: " << error << "\n";
      return 2;
    }
  }
  if (FLAGS_perf) return RunPerf();
  ExperimentOptions options;
  options.separator_size = FLAGS_separator_size;
  options.device.iterations_per_step = FLAGS_device_iterations;
  options.device.summary_prior_floor = FLAGS_device_prior_floor;
  options.server.max_iterations = FLAGS_server_iterations;
  options.simulation.step_period_s = FLAGS_step_period_s;
  options.simulation.comm_lag_s = FLAGS_comm_lag_s;
  if (!FLAGS_plot_dir.empty()) {
    for (const std::string& step : Split(FLAGS_snapshot_steps)) {
      options.simulation.snapshot_steps.push_back(std::atoi(step.c_str()));
    }
  }
  Status status = ParseServerTime(FLAGS_server_time, &options.simulation);
  if (!status.ok()) {
    std::cerr << "csslam_bench: " << status.message() << "\n";
    return 2;
  }
  const std::vector<std::string> configs = Split(FLAGS_configs);
  for (const std::string& name : configs) {
    Configuration c;
    status = ParseConfiguration(name, &c);
    if (!status.ok()) {
      std::cerr << "csslam_bench: " << status.message() << "\n";
      return 2;
    }
  }
  std::cerr << "loading " << FLAGS_dataset << " and its pseudo ground truth...\n";
  LoadedDataset dataset;
  status = LoadDataset(FLAGS_dataset, FLAGS_poses_per_step, FLAGS_max_steps, false,
                       FLAGS_cache_dir.empty() ? DefaultCacheDir() : FLAGS_cache_dir,
                       &dataset);
  if (!status.ok()) {
    std::cerr << "csslam_bench: " << status.message() << "\n";
    return 1;
  }
  std::cerr << dataset.graph.NumPoses() << " poses, " << dataset.steps.size()
            << " steps; pseudo ground truth "
            << (dataset.ground_truth.from_cache ? "from cache" : "computed") << "\n";

  std::vector<Row> rows;
  for (size_t i = 0; i < configs.size(); ++i) {
    Row row{configs[i], {}};
    SimulationResult result;
    const std::string label =
        "[" + std::to_string(i + 1) + "/" + std::to_string(configs.size()) + "] " + configs[i];
    status = RunOne(dataset, configs[i], options, label, &row.metrics, &result);
    if (!status.ok()) {
      std::cerr << "csslam_bench: " << status.message() << "\n";
      return 1;
    }
    if (!FLAGS_plot_dir.empty()) {
      status = WriteTrajectories(FLAGS_plot_dir, configs[i], dataset.graph.pose_type(),
                                 FLAGS_step_period_s, row.metrics, result.server_estimate);
      if (status.ok()) {
        status = WriteSnapshots(FLAGS_plot_dir, configs[i], dataset.graph.pose_type(), result);
      }
      if (!status.ok()) {
        std::cerr << "csslam_bench: " << status.message() << "\n";
        return 1;
      }
    }
    rows.push_back(std::move(row));
  }
  const bool is_m3500 =
      std::filesystem::path(FLAGS_dataset).filename() == "manhattan.g2o" &&
      FLAGS_max_steps == 0 && FLAGS_separator_size == 300 && FLAGS_poses_per_step == 10;
  std::printf("\n%s, %d poses, W=%d, %d poses/step, %.3f s/step, lag %.3f s, server time %s",
              FLAGS_dataset.c_str(), dataset.graph.NumPoses(), FLAGS_separator_size,
              FLAGS_poses_per_step, FLAGS_step_period_s, FLAGS_comm_lag_s,
              FLAGS_server_time.c_str());
  // Table II for a landmark (visual-inertial) data set in the paper's setting.
  const bool is_vio_setting = dataset.graph.NumLandmarks() > 0 && FLAGS_separator_size == 200 &&
                              FLAGS_poses_per_step == 10;
  PrintTable(rows, is_m3500         ? PaperTable::kPoseGraphM3500
                   : is_vio_setting ? PaperTable::kVisualInertial
                                    : PaperTable::kNone);

  if (!FLAGS_output_csv.empty()) {
    std::ofstream csv(FLAGS_output_csv);
    csv << "config,translation_error_m,rotation_error_rad,server_time_s,message_floats,"
           "summaries_rejected,device_solve_time_p99_s\n";
    for (const Row& row : rows) {
      const RunMetrics& m = row.metrics;
      csv << row.config << "," << m.translation_error_m.mean << ","
          << m.rotation_error_rad.mean << "," << m.server_time_s.mean << ","
          << m.message_floats_mean << "," << m.summaries_rejected << ","
          << m.device_solve_time_s.p99 << "\n";
    }
  }
  if (!FLAGS_output_json.empty()) {
    std::vector<std::pair<std::string, const RunMetrics*>> runs;
    for (const Row& row : rows) runs.emplace_back(row.config, &row.metrics);
    status = WriteExperimentJson(FLAGS_output_json, FLAGS_dataset, dataset, runs);
    if (!status.ok()) {
      std::cerr << "csslam_bench: " << status.message() << "\n";
      return 1;
    }
  }

  // Sweeps: error against separator size, and against link lag.
  struct Sweep {
    const char* name;
    std::string values;
  };
  for (const Sweep& sweep : {Sweep{"separator_size", FLAGS_sweep_separator_sizes},
                             Sweep{"comm_lag_s", FLAGS_sweep_comm_lag_s}}) {
    const std::vector<std::string> values = Split(sweep.values);
    if (values.empty()) continue;
    std::ostringstream table;
    table << sweep.name << ",config,translation_error_m,rotation_error_rad,message_floats,"
                           "summaries_rejected\n";
    std::printf("\nsweep over %s\n%-12s %-16s %10s %10s %10s %8s\n", sweep.name, sweep.name,
                "configuration", "transl(m)", "rot(rad)", "#float", "rejected");
    for (const std::string& value : values) {
      ExperimentOptions swept = options;
      char* end = nullptr;
      const double number = std::strtod(value.c_str(), &end);
      if (end == value.c_str() || *end != '\0' || !(number >= 0)) {
        std::cerr << "csslam_bench: bad sweep value '" << value << "'\n";
        return 2;
      }
      if (std::string(sweep.name) == "separator_size") {
        swept.separator_size = static_cast<int>(number);
        if (swept.separator_size < 1) {
          std::cerr << "csslam_bench: separator sizes must be >= 1\n";
          return 2;
        }
      } else {
        swept.simulation.comm_lag_s = number;
      }
      for (const std::string& name : Split(FLAGS_sweep_configs)) {
        RunMetrics metrics;
        SimulationResult result;
        status = RunOne(dataset, name, swept, std::string(sweep.name) + "=" + value + " " + name,
                        &metrics, &result);
        if (!status.ok()) {
          std::cerr << "csslam_bench: " << status.message() << "\n";
          return 1;
        }
        std::printf("%-12s %-16s %10.4f %10.5f %10.0f %8d\n", value.c_str(), name.c_str(),
                    metrics.translation_error_m.mean, metrics.rotation_error_rad.mean,
                    metrics.message_floats_mean, metrics.summaries_rejected);
        table << value << "," << name << "," << metrics.translation_error_m.mean << ","
              << metrics.rotation_error_rad.mean << "," << metrics.message_floats_mean << ","
              << metrics.summaries_rejected << "\n";
      }
    }
    if (!FLAGS_plot_dir.empty()) {
      std::filesystem::create_directories(FLAGS_plot_dir);
      std::ofstream(std::filesystem::path(FLAGS_plot_dir) /
                    (std::string("sweep_") + sweep.name + ".csv"))
          << table.str();
    }
  }
  return 0;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  gflags::SetUsageMessage(
      "Runs several configurations on one dataset and prints the paper's table.\n"
      "  csslam_bench [--dataset=FILE] [--configs=a,b,...] [--sweep_separator_sizes=...]");
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  google::InitGoogleLogging(argv[0]);
  FLAGS_logtostderr = true;
  if (const int usage = csslam::RefuseLeftoverArguments("csslam_bench", argc, argv)) return usage;
  return csslam::Run();
}
