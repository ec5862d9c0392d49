// csslam_bench: several configurations on one dataset, the paper's table beside ours,
// separator-size and link-lag sweeps, JSON/CSV outputs and plots.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <sstream>

#include <gflags/gflags.h>

#include "apps/experiment_flags.h"
#include "apps/experiment_io.h"
#include "apps/map_bench.h"
#include "apps/output_file.h"
#include "apps/paper_reference.h"
#include "apps/progress.h"
#include "apps/tool.h"
#include "datasets/g2o_io.h"
#include "offload/experiment.h"
#include "offload/perf_report.h"

// The flags csslam_bench shares with csslam_run (--dataset, --separator_size, ...,
// --output_json, --trajectory_dir) are in experiment_flags.cc.
DEFINE_string(configs,
              "fixed-lag,baseline,temporal,spatial,temporal+s,temporal+lc,temporal+s+lc,"
              "spatial+s+lc",
              "comma-separated configurations");
DEFINE_string(config, "", "one configuration: the same as --configs=NAME");
DEFINE_int32(devices, 0,
             "K >= 1: devices that map together (simulated runtime): --dataset cut into K "
             "consecutive segments, one device each, run on one shared map and alone (a "
             "session each), every device scored in its own frame against the joint "
             "per-step batch optimum; configurations with a server (default temporal). 0: "
             "the single-device bench");
DEFINE_string(sweep_separator_sizes, "",
              "comma-separated W values: error against separator size for the sweep "
              "configurations");
DEFINE_string(sweep_comm_lag_s, "", "comma-separated lags (s): error against link lag");
DEFINE_string(sweep_configs, "",
              "configurations of the sweeps (default: those of --configs or --config when "
              "given, else temporal,temporal+lc,temporal+s+lc)");
DEFINE_string(output_csv, "", "write the table here as CSV");
DEFINE_string(plot_dir, "",
              "write per-step trajectories, sweep CSVs and (with python3-matplotlib) PNG "
              "plots here");
DEFINE_string(snapshot_steps, "120,240,349",
              "steps at which the device window and server map are saved for the map plot "
              "(with --plot_dir)");
DEFINE_bool(perf, false,
            "cost report instead of the table: device solve time per step (mean, median, "
            "p99, max), server wall time per cycle (mean, p99, max) and device estimator "
            "bytes, the whole-window device solve and the condensed one side by side, "
            "medians over --perf_repeats runs (no pseudo ground truth)");
DEFINE_int32(perf_repeats, 3, "--perf: runs per configuration and variant");
DEFINE_string(perf_configs, "temporal,temporal+s+lc", "--perf: configurations");
DEFINE_bool(perf_whole, true,
            "--perf: also run the whole-window device solve (the state before the "
            "condensed core), side by side");
DEFINE_string(perf_variants, "whole,condensed",
              "--perf: device variants run side by side: whole (the whole window solved "
              "every step: DeviceOptions::condense_core off), condensed (the live part "
              "with the summary's core condensed onto it, the default, as "
              "--device_inline_relinearization says), condensed-recentered (condensed, "
              "and the core only recentered inside a step whatever the manifold)");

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
  Progress progress("  " + label, static_cast<int>(dataset.steps.size()), FLAGS_progress, FLAGS_progress_period_s);
  status = RunExperiment(dataset.graph.pose_type(), dataset.steps, dataset.ground_truth,
                         configuration, options,
                         [&](int step, int) { progress.Update(step + 1); }, metrics, result);
  progress.Finish();
  return status;
}

// With --ground_truth, two more columns: the errors against the true poses.
void PrintTable(const std::vector<Row>& rows, PaperTable table, const LoadedDataset& dataset) {
  const bool show_paper = table != PaperTable::kNone;
  const bool show_truth = !dataset.true_poses.empty();
  std::printf("\n%-16s %10s %10s %10s %10s %8s", "configuration", "transl(m)", "rot(rad)",
              "server(s)", "#float", "rejected");
  if (show_truth) std::printf(" %11s %11s", "true.t(m)", "true.r(rad)");
  if (show_paper) std::printf("   | paper: %8s %8s %7s %7s", "transl", "rot", "server", "#float");
  std::printf("\n");
  for (const Row& row : rows) {
    const RunMetrics& m = row.metrics;
    std::printf("%-16s %10.4f %10.5f %10.4f %10.0f %8d", row.config.c_str(),
                m.translation_error_m.mean, m.rotation_error_rad.mean, m.server_time_s.mean,
                m.message_floats_mean, m.summaries_rejected);
    if (show_truth) {
      const TrueErrors truth = ComputeTrueErrors(dataset, m);
      std::printf(" %11.4f %11.5f", truth.translation_m.mean, truth.rotation_rad.mean);
    }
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

// Everything the bench will run, checked before any work.
struct Plan {
  ExperimentOptions options;
  std::vector<std::string> configs;
  std::vector<std::string> sweep_configs;
  std::vector<std::int64_t> sweep_separator_sizes;
  std::vector<double> sweep_comm_lags;
  std::vector<std::string> perf_configs;
  struct Variant {
    std::string name;
    bool condense_core;
    bool recenter;  // InlineRelinearization::kRecenter
  };
  std::vector<Variant> perf_variants;
};

bool IsDefault(const char* flag) { return gflags::GetCommandLineFlagInfoOrDie(flag).is_default; }

void CheckConfigs(const char* flag, const std::vector<std::string>& names, FlagChecks* checks) {
  checks->Require(!names.empty(), std::string("--") + flag + " names no configuration");
  for (const std::string& name : names) {
    Configuration c;
    const Status status = ParseConfiguration(name, &c);
    checks->Require(status.ok(), std::string("--") + flag + ": " + status.message());
  }
}

// 0 and a plan, or the exit status after the errors were printed.
int MakePlan(Plan* plan) {
  FlagChecks checks;
  CheckExperimentFlags(&checks, &plan->options);
  checks.OutputFile("output_csv", FLAGS_output_csv)
      .OutputDir("plot_dir", FLAGS_plot_dir)
      .Int("perf_repeats", FLAGS_perf_repeats, 1, 1000)
      .Require(FLAGS_config.empty() || IsDefault("configs"),
               "give --config or --configs, not both");
  plan->configs = Split(FLAGS_config.empty() ? FLAGS_configs : FLAGS_config);
  if (!IsDefault("devices") && FLAGS_config.empty() && IsDefault("configs")) {
    plan->configs = {"temporal"};
  }
  CheckConfigs(FLAGS_config.empty() ? "configs" : "config", plan->configs, &checks);
  if (!IsDefault("devices")) {
    CheckMapBenchFlags(FLAGS_devices, plan->configs, &checks);
    checks.Require(!FLAGS_perf && FLAGS_sweep_separator_sizes.empty() &&
                       FLAGS_sweep_comm_lag_s.empty() && FLAGS_plot_dir.empty() &&
                       FLAGS_output_csv.empty(),
                   "--devices takes no --perf, sweeps, --plot_dir or --output_csv");
  }
  // The sweeps run what was asked: --sweep_configs, else --configs/--config when given,
  // else three configurations (all eight would take eight times as long).
  if (!FLAGS_sweep_configs.empty()) {
    plan->sweep_configs = Split(FLAGS_sweep_configs);
    CheckConfigs("sweep_configs", plan->sweep_configs, &checks);
  } else if (!FLAGS_config.empty() || !IsDefault("configs")) {
    plan->sweep_configs = plan->configs;
  } else {
    plan->sweep_configs = {"temporal", "temporal+lc", "temporal+s+lc"};
  }
  checks.IntList("sweep_separator_sizes", FLAGS_sweep_separator_sizes, 1, 100000,
                 &plan->sweep_separator_sizes)
      .RealList("sweep_comm_lag_s", FLAGS_sweep_comm_lag_s, 0.0, 3600.0,
                &plan->sweep_comm_lags);
  std::vector<std::int64_t> snapshots;
  checks.IntList("snapshot_steps", FLAGS_snapshot_steps, 0, 100000000, &snapshots);
  if (!FLAGS_plot_dir.empty()) {
    for (const std::int64_t step : snapshots) {
      plan->options.simulation.snapshot_steps.push_back(static_cast<int>(step));
    }
  }
  if (FLAGS_perf) {
    plan->perf_configs = Split(FLAGS_perf_configs);
    CheckConfigs("perf_configs", plan->perf_configs, &checks);
    for (const std::string& variant : Split(FLAGS_perf_variants)) {
      if (variant == "whole") {
        if (FLAGS_perf_whole) plan->perf_variants.push_back({variant, false, false});
      } else if (variant == "condensed") {
        plan->perf_variants.push_back({variant, true, false});
      } else if (variant == "condensed-recentered") {
        plan->perf_variants.push_back({variant, true, true});
      } else {
        checks.Require(false, "--perf_variants: unknown variant '" + variant +
                                  "' (whole, condensed, condensed-recentered)");
      }
    }
    checks.Require(!plan->perf_variants.empty(), "--perf_variants: no variant to run");
  }
  return checks.ok() ? 0 : checks.Report();
}

// For scripts/plot.py: the dataset and setting (the plots' titles) and the table in its
// order, ours beside the paper's (the bar chart): PLOT_DIR/plot_info.json.
Status WritePlotInfo(const std::vector<Row>& rows, PaperTable table,
                     const LoadedDataset& dataset) {
  nlohmann::ordered_json info;
  info["dataset"] = std::filesystem::path(FLAGS_dataset).filename().string();
  char setting[256];
  std::snprintf(setting, sizeof(setting),
                "W=%d, %d poses/step every %s s, lag %s s, server time %s",
                FLAGS_separator_size, FLAGS_poses_per_step,
                ShortestDouble(FLAGS_step_period_s).c_str(),
                ShortestDouble(FLAGS_comm_lag_s).c_str(), FLAGS_server_time.c_str());
  info["setting"] = setting;
  info["steps"] = dataset.steps.size();
  info["rows"] = nlohmann::ordered_json::array();
  for (const Row& row : rows) {
    nlohmann::ordered_json r;
    r["config"] = row.config;
    r["translation_error_m"] = row.metrics.translation_error_m.mean;
    r["rotation_error_rad"] = row.metrics.rotation_error_rad.mean;
    const PaperRow* paper = PaperReference(table, row.config);
    if (paper != nullptr && !std::isnan(paper->translation_m)) {
      r["paper_translation_m"] = paper->translation_m;
      r["paper_rotation_rad"] = paper->rotation_rad;
    }
    info["rows"].push_back(r);
  }
  return WriteJsonFile((std::filesystem::path(FLAGS_plot_dir) / "plot_info.json").string(),
                       info);
}

// --perf: the cost of each configuration, before (whole-window device solve) and after
// (condensed core) side by side; the variants alternate within each repeat so that
// both see the same machine load.
int RunPerf(const Plan& plan) {
  PoseGraph graph;
  G2oReadOptions read_options;
  read_options.repair_information = gflags::GetCommandLineFlagInfoOrDie(
                                        "repair_information").current_value == "true";
  Status status = ReadG2o(FLAGS_dataset, read_options, &graph);
  if (!status.ok()) return Fail(status.message(), kExitFailure);
  std::vector<Step> steps = MakeSteps(graph, FLAGS_poses_per_step);
  if (FLAGS_max_steps > 0 && static_cast<int>(steps.size()) > FLAGS_max_steps) {
    steps.resize(FLAGS_max_steps);
  }
  PerfStreamOptions options;
  options.separator_size = plan.options.separator_size;
  options.server = plan.options.server;
  options.simulation = plan.options.simulation;
  std::printf("%s, %d poses, %zu steps, W=%d, server time %s, %d repeats (medians over "
              "repeats; times in ms)\n",
              FLAGS_dataset.c_str(), graph.NumPoses(), steps.size(), FLAGS_separator_size,
              FLAGS_server_time.c_str(), FLAGS_perf_repeats);
  std::printf("%-16s %-16s %9s %9s %9s %9s %9s %9s %9s %9s %9s %9s %9s %11s\n",
              "configuration", "device", "dev.mean", "dev.med", "dev.p99", "dev.max",
              "srv.mean", "srv.p99", "srv.max",
              "apply.med", "apply.p99", "maint.med", "maint.p99", "dev.bytes");
  const std::vector<Plan::Variant>& variants = plan.perf_variants;
  // Where the device's step goes, medians over steps (then over repeats), printed after
  // the table: the window solve's parts (WindowSolverSummary) and the core's
  // relinearizations inside the step.
  std::string breakdown;
  char line[512];
  for (const std::string& name : plan.perf_configs) {
    Configuration configuration;
    ParseConfiguration(name, &configuration);  // checked in MakePlan
    // Per variant, per repeat: the figures of one run.
    std::vector<std::vector<std::vector<double>>> figures(variants.size());
    std::vector<std::int64_t> bytes(variants.size(), 0);
    for (int r = 0; r < FLAGS_perf_repeats; ++r) {
      for (size_t v = 0; v < variants.size(); ++v) {
        DeviceOptions& device = options.device;
        device = DeviceOptions();
        device.iterations_per_step = plan.options.device.iterations_per_step;
        device.summary_prior_floor = plan.options.device.summary_prior_floor;
        device.summary_prior_floor_scope = plan.options.device.summary_prior_floor_scope;
        device.inline_relinearization = plan.options.device.inline_relinearization;
        device.condense_core = variants[v].condense_core;
        if (variants[v].recenter) {
          device.inline_relinearization = InlineRelinearization::kRecenter;
        }
        PerfStreamResult result;
        Progress::ClearLine();
        std::fprintf(stderr, "  %s %s run %d/%d\n", name.c_str(), variants[v].name.c_str(),
                     r + 1, FLAGS_perf_repeats);
        status = RunPerfStream(graph.pose_type(), steps, configuration, options, &result);
        if (!status.ok()) return Fail(status.message(), kExitFailure);
        const StepTimeFigures step = SummarizeStepTimes(result.device_solve_s);
        figures[v].push_back({step.mean, step.median, step.p99, step.max,
                              Mean(result.server_cycle_s),
                              Quantile(result.server_cycle_s, 0.99),
                              Quantile(result.server_cycle_s, 1.0),
                              Quantile(result.summary_apply_s, 0.5),
                              Quantile(result.summary_apply_s, 0.99),
                              Quantile(result.maintenance_s, 0.5),
                              Quantile(result.maintenance_s, 0.99)});
        auto part = [&](double WindowSolverSummary::*field) {
          std::vector<double> values;
          for (const WindowSolverSummary& w : result.window) values.push_back(w.*field);
          return Quantile(values, 0.5);
        };
        figures[v].back().insert(
            figures[v].back().end(),
            {part(&WindowSolverSummary::setup_time_s),
             part(&WindowSolverSummary::analysis_time_s),
             part(&WindowSolverSummary::linearization_time_s),
             part(&WindowSolverSummary::evaluation_time_s),
             part(&WindowSolverSummary::factorization_time_s),
             part(&WindowSolverSummary::linear_solve_time_s),
             Quantile(result.relinearization_s, 0.5)});
        bytes[v] = std::max(bytes[v], result.max_device_bytes);
      }
    }
    constexpr size_t kTableFigures = 11;  // the rest: the breakdown
    for (size_t v = 0; v < variants.size(); ++v) {
      std::printf("%-16s %-16s", name.c_str(), variants[v].name.c_str());
      std::snprintf(line, sizeof(line), "%-16s %-16s", name.c_str(), variants[v].name.c_str());
      breakdown += line;
      for (size_t f = 0; f < figures[v].front().size(); ++f) {
        std::vector<double> over_repeats;
        for (const std::vector<double>& run : figures[v]) over_repeats.push_back(run[f]);
        const double ms = 1e3 * Quantile(over_repeats, 0.5);
        if (f < kTableFigures) {
          std::printf(" %9.3f", ms);
        } else {
          std::snprintf(line, sizeof(line), " %9.3f", ms);
          breakdown += line;
        }
      }
      std::printf(" %11lld\n", static_cast<long long>(bytes[v]));
      breakdown += "\n";
    }
  }
  std::printf("\nthe device's step by part (medians over steps, ms): the window solve's setup, "
              "symbolic analysis, linearization, cost evaluations, factorizations, linear "
              "solves; the core's relinearizations in the step\n");
  std::printf("%-16s %-16s %9s %9s %9s %9s %9s %9s %9s\n", "configuration", "device", "setup",
              "analysis", "linearize", "evaluate", "factor", "solve", "relin");
  std::printf("%s", breakdown.c_str());
  return kExitSuccess;
}

// The per-configuration files (steps CSV, TUM trajectories) into each folder asked for.
Status WriteRunFiles(const std::string& config, const LoadedDataset& dataset,
                     const RunMetrics& metrics, const SimulationResult& result) {
  for (const std::string& dir : {FLAGS_trajectory_dir, FLAGS_plot_dir}) {
    if (dir.empty()) continue;
    const Status status = WriteTrajectories(dir, config, dataset, FLAGS_step_period_s,
                                            metrics, result.server_estimate);
    if (!status.ok()) return status;
    if (FLAGS_trajectory_dir == FLAGS_plot_dir) break;
  }
  if (FLAGS_plot_dir.empty()) return Status::Ok();
  return WriteSnapshots(FLAGS_plot_dir, config, dataset.graph.pose_type(), result);
}

int Run() {
  Plan plan;
  if (const int code = MakePlan(&plan); code != 0) return code;
  if (FLAGS_perf) return RunPerf(plan);
  if (!IsDefault("devices")) return RunMapBench(FLAGS_devices, plan.configs, plan.options);
  const ExperimentOptions& options = plan.options;
  const std::vector<std::string>& configs = plan.configs;
  std::cerr << "loading " << FLAGS_dataset << " and its pseudo ground truth...\n";
  LoadedDataset dataset;
  Status status = LoadDatasetFromFlags(&dataset);
  if (!status.ok()) return Fail(status.message(), kExitFailure);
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
    if (!status.ok()) return Fail(status.message(), kExitFailure);
    status = WriteRunFiles(configs[i], dataset, row.metrics, result);
    if (!status.ok()) return Fail(status.message(), kExitFailure);
    rows.push_back(std::move(row));
  }
  const bool is_m3500 =
      std::filesystem::path(FLAGS_dataset).filename() == "manhattan.g2o" &&
      FLAGS_max_steps == 0 && FLAGS_separator_size == 300 && FLAGS_poses_per_step == 10;
  std::printf("%s, %d poses, W=%d, %d poses/step, %.3f s/step, lag %.3f s, server time %s\n",
              FLAGS_dataset.c_str(), dataset.graph.NumPoses(), FLAGS_separator_size,
              FLAGS_poses_per_step, FLAGS_step_period_s, FLAGS_comm_lag_s,
              FLAGS_server_time.c_str());
  // Table II for a landmark (visual-inertial) data set in the paper's setting.
  const bool is_vio_setting = dataset.graph.NumLandmarks() > 0 && FLAGS_separator_size == 200 &&
                              FLAGS_poses_per_step == 10;
  const PaperTable paper = is_m3500         ? PaperTable::kPoseGraphM3500
                           : is_vio_setting ? PaperTable::kVisualInertial
                                            : PaperTable::kNone;
  PrintTable(rows, paper, dataset);
  std::fflush(stdout);
  if (!FLAGS_plot_dir.empty()) {
    status = WritePlotInfo(rows, paper, dataset);
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  }

  if (!FLAGS_output_csv.empty()) {
    std::ostringstream csv;
    const bool with_truth = !dataset.true_poses.empty();
    csv << "config,translation_error_m,rotation_error_rad,server_time_s,message_floats,"
           "summaries_rejected,device_solve_time_p99_s"
        << (with_truth ? ",translation_error_vs_true_m,rotation_error_vs_true_rad" : "")
        << "\n";
    for (const Row& row : rows) {
      const RunMetrics& m = row.metrics;
      csv << row.config << "," << m.translation_error_m.mean << ","
          << m.rotation_error_rad.mean << "," << m.server_time_s.mean << ","
          << m.message_floats_mean << "," << m.summaries_rejected << ","
          << m.device_solve_time_s.p99;
      if (with_truth) {
        const TrueErrors truth = ComputeTrueErrors(dataset, m);
        csv << "," << truth.translation_m.mean << "," << truth.rotation_rad.mean;
      }
      csv << "\n";
    }
    status = WriteOutputFile(FLAGS_output_csv, csv.str());
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  }
  if (!FLAGS_output_json.empty()) {
    std::vector<std::pair<std::string, const RunMetrics*>> runs;
    for (const Row& row : rows) runs.emplace_back(row.config, &row.metrics);
    status = WriteJsonFile(FLAGS_output_json, ExperimentJson(FLAGS_dataset, dataset, runs));
    if (!status.ok()) return Fail(status.message(), kExitFailure);
  }

  // Sweeps: error against separator size, and against link lag.
  struct Sweep {
    const char* name;
    std::vector<double> values;
  };
  const std::vector<double> sizes(plan.sweep_separator_sizes.begin(),
                                  plan.sweep_separator_sizes.end());
  for (const Sweep& sweep : {Sweep{"separator_size", sizes},
                             Sweep{"comm_lag_s", plan.sweep_comm_lags}}) {
    if (sweep.values.empty()) continue;
    const bool is_size = std::string(sweep.name) == "separator_size";
    std::ostringstream table;
    table << sweep.name << ",config,translation_error_m,rotation_error_rad,message_floats,"
                           "summaries_rejected\n";
    std::printf("\nsweep over %s\n%-12s %-16s %10s %10s %10s %8s\n", sweep.name, sweep.name,
                "configuration", "transl(m)", "rot(rad)", "#float", "rejected");
    for (const double number : sweep.values) {
      ExperimentOptions swept = options;
      const std::string value =
          is_size ? std::to_string(static_cast<int>(number)) : ShortestDouble(number);
      if (is_size) {
        swept.separator_size = static_cast<int>(number);
      } else {
        swept.simulation.comm_lag_s = number;
      }
      for (const std::string& name : plan.sweep_configs) {
        RunMetrics metrics;
        SimulationResult result;
        status = RunOne(dataset, name, swept, std::string(sweep.name) + "=" + value + " " + name,
                        &metrics, &result);
        if (!status.ok()) return Fail(status.message(), kExitFailure);
        std::printf("%-12s %-16s %10.4f %10.5f %10.0f %8d\n", value.c_str(), name.c_str(),
                    metrics.translation_error_m.mean, metrics.rotation_error_rad.mean,
                    metrics.message_floats_mean, metrics.summaries_rejected);
        std::fflush(stdout);
        table << value << "," << name << "," << metrics.translation_error_m.mean << ","
              << metrics.rotation_error_rad.mean << "," << metrics.message_floats_mean << ","
              << metrics.summaries_rejected << "\n";
      }
    }
    if (!FLAGS_plot_dir.empty()) {
      status = WriteOutputFile((std::filesystem::path(FLAGS_plot_dir) /
                                (std::string("sweep_") + sweep.name + ".csv"))
                                   .string(),
                               table.str());
      if (!status.ok()) return Fail(status.message(), kExitFailure);
    }
  }
  return kExitSuccess;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  const int code = csslam::InitTool(
      "csslam_bench",
      "runs several configurations on one dataset and prints the paper's table beside "
      "ours, with optional sweeps.\n"
      "  csslam_bench [--dataset=FILE] [--configs=a,b,...] [--sweep_separator_sizes=50,100] "
      "[--output_json=FILE] [--output_csv=FILE] [--plot_dir=DIR]\n"
      "  csslam_bench --devices=K [--dataset=FILE] [--configs=temporal,...] "
      "[--output_json=FILE]",
      &argc, &argv);
  if (code >= 0) return code;
  return csslam::Run();
}
