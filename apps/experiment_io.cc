#include "apps/experiment_io.h"

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include "apps/output_file.h"
#include "apps/tool.h"
#include "datasets/g2o_io.h"
#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "datasets/tum_io.h"
#include "offload/server_time_trace.h"

namespace csslam {

std::string DefaultCacheDir() {
  if (const char* xdg = std::getenv("XDG_CACHE_HOME"); xdg != nullptr && *xdg != '\0') {
    return std::string(xdg) + "/csslam";
  }
  if (const char* home = std::getenv("HOME"); home != nullptr && *home != '\0') {
    return std::string(home) + "/.cache/csslam";
  }
  return ".csslam_cache";
}

Status LoadDataset(const std::string& path, int poses_per_step, int max_steps,
                   bool repair_information, const std::string& cache_dir,
                   LoadedDataset* dataset) {
  if (poses_per_step < 1) return Status::Error("--poses_per_step must be >= 1");
  if (max_steps < 0) return Status::Error("--max_steps must be >= 0");
  G2oReadOptions read_options;
  read_options.repair_information = repair_information;
  Status status = ReadG2o(path, read_options, &dataset->graph);
  if (!status.ok()) return status;
  const std::int64_t max_poses = static_cast<std::int64_t>(max_steps) * poses_per_step;
  if (max_steps > 0 && dataset->graph.NumPoses() > max_poses) {
    // A prefix of the stream: its pseudo ground truth is the full one's prefix.
    dataset->graph = dataset->graph.Prefix(static_cast<int>(max_poses));
  }
  dataset->steps = MakeSteps(dataset->graph, poses_per_step);
  PseudoGroundTruthOptions options;
  options.poses_per_step = poses_per_step;
  options.cache_dir = cache_dir;
  return ComputePseudoGroundTruth(dataset->graph, options, &dataset->ground_truth);
}

Status ParseServerTime(const std::string& text, SimulationOptions* simulation) {
  simulation->fixed_server_time = false;
  simulation->server_time_s = 0.0;
  simulation->trace = ServerTimeTrace();
  if (text == "measured") return Status::Ok();
  const std::string trace = "trace:";
  if (text.rfind(trace, 0) == 0) {
    const Status status = ReadServerTimeTrace(text.substr(trace.size()), &simulation->trace);
    if (status.ok() && simulation->trace.empty()) {
      return Status::Error(text + ": no step, cycle or package times");
    }
    return status;
  }
  const std::string prefix = "fixed:";
  if (text.rfind(prefix, 0) == 0) {
    char* end = nullptr;
    const std::string number = text.substr(prefix.size());
    const double value = std::strtod(number.c_str(), &end);
    if (!number.empty() && end != nullptr && *end == '\0' && value >= 0.0 &&
        std::isfinite(value)) {
      simulation->fixed_server_time = true;
      simulation->server_time_s = value;
      return Status::Ok();
    }
  }
  return Status::Error("--server_time must be 'measured', 'fixed:SECONDS' (SECONDS >= 0) or "
                       "'trace:FILE', got '" + text + "'");
}

namespace {

using Json = nlohmann::ordered_json;

Json StatisticJson(const Statistic& s) {
  return Json{{"mean", s.mean}, {"rmse", s.rmse}, {"max", s.max}};
}

}  // namespace

Json ExperimentJson(const std::string& dataset_path, const LoadedDataset& dataset,
                    const std::vector<std::pair<std::string, const RunMetrics*>>& runs) {
  Json json;
  json["dataset"] = dataset_path;
  json["poses"] = dataset.graph.NumPoses();
  json["steps"] = dataset.steps.size();
  json["settings"] = FlagSettingsJson();
  json["runs"] = Json::array();
  for (const auto& [config, metrics] : runs) {
    json["runs"].push_back(RunJson(config, *metrics, dataset));
  }
  return json;
}

Status LoadTruePoses(const std::string& path, LoadedDataset* dataset) {
  PoseGraph truth;
  const Status status = ReadG2o(path, G2oReadOptions(), &truth);
  if (!status.ok()) return status;
  if (truth.pose_type() != dataset->graph.pose_type()) {
    return Status::Error(path + ": its poses are " + VariableTypeName(truth.pose_type()) +
                         ", the dataset's " + VariableTypeName(dataset->graph.pose_type()));
  }
  dataset->true_poses.clear();
  for (const Step& step : dataset->steps) {
    for (const Key key : step.new_poses) {
      const auto vertex = truth.vertices.find(key);
      if (vertex == truth.vertices.end()) {
        return Status::Error(path + ": no pose " + std::to_string(key) +
                             " (the ground truth must hold every pose of the dataset)");
      }
      dataset->true_poses[key] = vertex->second.value;
    }
  }
  return Status::Ok();
}

TrueErrors ComputeTrueErrors(const LoadedDataset& dataset, const RunMetrics& metrics) {
  TrueErrors errors;
  if (dataset.true_poses.empty()) return errors;
  const VariableType type = dataset.graph.pose_type();
  for (const StepError& e : metrics.per_step) {
    const Eigen::VectorXd& truth = dataset.true_poses.at(e.newest);
    errors.per_step_translation_m.push_back(
        (Translation(type, e.device) - Translation(type, truth)).norm());
    errors.per_step_rotation_rad.push_back(RotationAngleBetween(type, truth, e.device));
  }
  errors.translation_m = Statistic::Of(errors.per_step_translation_m);
  errors.rotation_rad = Statistic::Of(errors.per_step_rotation_rad);
  return errors;
}

Json RunJson(const std::string& config, const RunMetrics& m, const LoadedDataset& dataset) {
  Json json;
  json["config"] = config;
  json["translation_error_m"] = StatisticJson(m.translation_error_m);
  json["rotation_error_rad"] = StatisticJson(m.rotation_error_rad);
  json["translation_error_all_new_poses_m"] = StatisticJson(m.translation_error_all_new_m);
  if (!dataset.true_poses.empty()) {  // --ground_truth
    const TrueErrors truth = ComputeTrueErrors(dataset, m);
    json["translation_error_vs_true_m"] = StatisticJson(truth.translation_m);
    json["rotation_error_vs_true_rad"] = StatisticJson(truth.rotation_rad);
  }
  json["server_time_s"] = {{"mean", m.server_time_s.mean}, {"max", m.server_time_s.max}};
  json["loop_closure_package_time_s"] = {{"mean", m.package_time_s.mean},
                                         {"max", m.package_time_s.max}};
  json["message_floats"] = {{"mean", m.message_floats_mean},
                            {"total", static_cast<long long>(m.message_floats_total)},
                            {"max", static_cast<long long>(m.message_floats_max)}};
  json["device_solve_time_s"] = {{"mean", m.device_solve_time_s.mean},
                                 {"p99", m.device_solve_time_s.p99}};
  json["summary_apply_time_s"] = {{"mean", m.summary_apply_time_s.mean},
                                  {"p99", m.summary_apply_time_s.p99}};
  json["device_maintenance_time_s"] = {{"mean", m.device_maintenance_time_s.mean},
                                       {"p99", m.device_maintenance_time_s.p99}};
  json["device_variables"] = {{"mean", m.device_variables.mean},
                              {"max", m.device_variables.max}};
  json["summaries_sent"] = m.summaries_sent;
  json["summaries_applied"] = m.summaries_applied;
  json["summaries_rejected"] = m.summaries_rejected;
  json["loop_closure_packages_sent"] = m.packages_sent;
  json["loop_closure_packages_applied"] = m.packages_applied;
  json["rejection_reasons"] = Json::object();
  for (const auto& [reason, count] : m.rejection_reasons) json["rejection_reasons"][reason] = count;
  json["steps_answered"] = m.steps_answered;
  json["device_estimator_bytes_max"] = static_cast<long long>(m.max_device_bytes);
  return json;
}

Status WriteTrajectories(const std::string& dir, const std::string& config,
                         const LoadedDataset& dataset, double step_period_s,
                         const RunMetrics& m,
                         const std::map<Key, Eigen::VectorXd>& server_estimate) {
  const VariableType type = dataset.graph.pose_type();
  const std::map<Key, double> times = PoseTimes(dataset.steps, step_period_s);
  const auto stamped = [&](const std::map<Key, Eigen::VectorXd>& values) {
    std::vector<TimedPose> poses;
    for (const auto& [key, value] : values) {
      const auto time = times.find(key);
      if (time != times.end()) poses.push_back({time->second, value});  // poses only
    }
    return poses;
  };
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error("cannot create " + dir + ": " + ec.message());
  const std::string base = (std::filesystem::path(dir) / config).string();
  std::ostringstream csv;
  csv << std::setprecision(17);  // the device's answers compared to the bit across builds
  csv << "step,time_s,pose,translation_error_m,rotation_error_rad,device,ground_truth,"
         "device_solve_time_s,summary_apply_time_s,device_maintenance_time_s,"
         "core_relinearizations,kept_core_variables,linear_solves,factorizations,"
         "relinearization_time_s,dense_factorization_time_s";
  const TrueErrors vs_true = ComputeTrueErrors(dataset, m);
  const bool with_truth = !vs_true.per_step_translation_m.empty();
  if (with_truth) csv << ",translation_error_vs_true_m,rotation_error_vs_true_rad";
  csv << "\n";
  for (size_t i = 0; i < m.per_step.size(); ++i) {
    const StepError& e = m.per_step[i];
    csv << e.step << "," << e.step * step_period_s << "," << e.newest << ","
        << e.translation_m << "," << e.rotation_rad << ",";
    for (int i = 0; i < e.device.size(); ++i) csv << (i ? " " : "") << e.device[i];
    csv << ",";
    for (int i = 0; i < e.ground_truth.size(); ++i) {
      csv << (i ? " " : "") << e.ground_truth[i];
    }
    csv << "," << e.solve_time_s << "," << e.summary_apply_time_s << ","
        << e.maintenance_time_s << "," << e.core_relinearizations << ","
        << e.kept_core_variables << "," << e.linear_solves << "," << e.factorizations
        << "," << e.relinearization_time_s << "," << e.dense_factorization_time_s;
    if (with_truth) {
      csv << "," << vs_true.per_step_translation_m[i] << ","
          << vs_true.per_step_rotation_rad[i];
    }
    csv << "\n";
  }
  Status s = WriteOutputFile(base + "_steps.csv", csv.str());
  if (!s.ok()) return s;
  std::vector<TimedPose> device, truth;
  for (const StepError& e : m.per_step) {
    device.push_back({times.at(e.newest), e.device});
    truth.push_back({times.at(e.newest), e.ground_truth});
  }
  s = WriteOutputFile(base + "_device.tum", TumText(type, device));
  if (!s.ok()) return s;
  s = WriteOutputFile(base + "_ground_truth.tum", TumText(type, truth));
  if (!s.ok()) return s;
  s = WriteOutputFile(base + "_ground_truth_map.tum",
                      TumText(type, stamped(dataset.ground_truth.final_values)));
  if (!s.ok()) return s;
  if (!server_estimate.empty()) {
    s = WriteOutputFile(base + "_server.tum", TumText(type, stamped(server_estimate)));
  }
  return s;
}

Status WriteSnapshots(const std::string& dir, const std::string& config, VariableType type,
                      const SimulationResult& result) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error("cannot create " + dir + ": " + ec.message());
  for (const StepRecord& record : result.steps) {
    if (record.device_window.empty()) continue;
    const std::string base = (std::filesystem::path(dir) /
                              (config + "_snapshot_" + std::to_string(record.answer.step)))
                                 .string();
    for (const auto& [suffix, values] :
         {std::pair<const char*, const std::map<Key, Eigen::VectorXd>*>{
              "_device.csv", &record.device_window},
          {"_server.csv", &record.server_estimate}}) {
      std::ostringstream out;
      out << "key,x,y,z\n";
      for (const auto& [key, value] : *values) {
        const Eigen::VectorXd t = Translation(type, value);
        out << key << "," << t[0] << "," << t[1] << "," << (t.size() > 2 ? t[2] : 0.0)
            << "\n";
      }
      const Status status = WriteOutputFile(base + suffix, out.str());
      if (!status.ok()) return status;
    }
  }
  return Status::Ok();
}

}  // namespace csslam
