#include "apps/experiment_io.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>

#include <gflags/gflags.h>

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
  if (max_steps > 0 && dataset->graph.NumPoses() > max_steps * poses_per_step) {
    // A prefix of the stream: its pseudo ground truth is the full one's prefix.
    dataset->graph = dataset->graph.Prefix(max_steps * poses_per_step);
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

void WriteStatistic(const std::string& key, const Statistic& s, JsonWriter* json) {
  json->Key(key).BeginObject().Field("mean", s.mean).Field("rmse", s.rmse).Field("max", s.max);
  json->EndObject();
}

}  // namespace

Status WriteExperimentJson(const std::string& path, const std::string& dataset_path,
                           const LoadedDataset& dataset,
                           const std::vector<std::pair<std::string, const RunMetrics*>>& runs) {
  std::ofstream out(path);
  if (!out) return Status::Error("cannot open " + path + " for writing");
  JsonWriter json(&out);
  json.BeginObject()
      .Field("dataset", dataset_path)
      .Field("poses", dataset.graph.NumPoses())
      .Field("steps", static_cast<int>(dataset.steps.size()));
  json.Key("settings").BeginObject();
  std::vector<gflags::CommandLineFlagInfo> flags;
  gflags::GetAllFlags(&flags);
  for (const gflags::CommandLineFlagInfo& flag : flags) {
    if (flag.filename.find("apps/") == std::string::npos) continue;  // the tool's own
    json.Field(flag.name, flag.current_value);
  }
  json.EndObject().Key("runs").BeginArray();
  for (const auto& [config, metrics] : runs) WriteRunJson(config, *metrics, &json);
  json.EndArray().EndObject();
  out << "\n";
  out.close();
  if (!out) return Status::Error("error writing " + path);
  return Status::Ok();
}

void WriteRunJson(const std::string& config, const RunMetrics& m, JsonWriter* json) {
  json->BeginObject().Field("config", config);
  WriteStatistic("translation_error_m", m.translation_error_m, json);
  WriteStatistic("rotation_error_rad", m.rotation_error_rad, json);
  WriteStatistic("translation_error_all_new_poses_m", m.translation_error_all_new_m, json);
  json->Key("server_time_s").BeginObject()
      .Field("mean", m.server_time_s.mean).Field("max", m.server_time_s.max).EndObject();
  json->Key("loop_closure_package_time_s").BeginObject()
      .Field("mean", m.package_time_s.mean).Field("max", m.package_time_s.max).EndObject();
  json->Key("message_floats").BeginObject()
      .Field("mean", m.message_floats_mean)
      .Field("total", static_cast<long long>(m.message_floats_total))
      .Field("max", static_cast<long long>(m.message_floats_max)).EndObject();
  json->Key("device_solve_time_s").BeginObject()
      .Field("mean", m.device_solve_time_s.mean).Field("p99", m.device_solve_time_s.p99)
      .EndObject();
  json->Key("summary_apply_time_s").BeginObject()
      .Field("mean", m.summary_apply_time_s.mean).Field("p99", m.summary_apply_time_s.p99)
      .EndObject();
  json->Key("device_maintenance_time_s").BeginObject()
      .Field("mean", m.device_maintenance_time_s.mean)
      .Field("p99", m.device_maintenance_time_s.p99).EndObject();
  json->Key("device_variables").BeginObject()
      .Field("mean", m.device_variables.mean).Field("max", m.device_variables.max)
      .EndObject();
  json->Field("summaries_sent", m.summaries_sent)
      .Field("summaries_applied", m.summaries_applied)
      .Field("summaries_rejected", m.summaries_rejected)
      .Field("loop_closure_packages_sent", m.packages_sent)
      .Field("loop_closure_packages_applied", m.packages_applied);
  json->Key("rejection_reasons").BeginObject();
  for (const auto& [reason, count] : m.rejection_reasons) json->Field(reason, count);
  json->EndObject();
  json->Field("steps_answered", m.steps_answered)
      .Field("device_estimator_bytes_max", static_cast<long long>(m.max_device_bytes));
  json->EndObject();
}

Status WriteTrajectories(const std::string& dir, const std::string& config,
                         VariableType type, double step_period_s, const RunMetrics& m,
                         const std::map<Key, Eigen::VectorXd>& server_estimate) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) return Status::Error("cannot create " + dir + ": " + ec.message());
  const std::string base = (std::filesystem::path(dir) / config).string();
  {
    std::ofstream csv(base + "_steps.csv");
    if (!csv) return Status::Error("cannot write " + base + "_steps.csv");
    csv << std::setprecision(10);
    csv << "step,time_s,pose,translation_error_m,rotation_error_rad,device,ground_truth,"
           "device_solve_time_s,summary_apply_time_s,device_maintenance_time_s,"
           "core_relinearizations,kept_core_variables,linear_solves,factorizations,"
           "relinearization_time_s,dense_factorization_time_s\n";
    for (const StepError& e : m.per_step) {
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
          << "," << e.relinearization_time_s << "," << e.dense_factorization_time_s << "\n";
    }
  }
  std::vector<TimedPose> device, truth, server;
  for (const StepError& e : m.per_step) {
    device.push_back({e.step * step_period_s, e.device});
    truth.push_back({e.step * step_period_s, e.ground_truth});
  }
  for (const auto& [key, value] : server_estimate) {
    server.push_back({static_cast<double>(key), value});
  }
  Status s = WriteTum(base + "_device.tum", type, device);
  if (!s.ok()) return s;
  s = WriteTum(base + "_ground_truth.tum", type, truth);
  if (!s.ok()) return s;
  if (!server.empty()) s = WriteTum(base + "_server.tum", type, server);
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
      std::ofstream out(base + suffix);
      if (!out) return Status::Error("cannot write " + base + suffix);
      out << "key,x,y,z\n";
      for (const auto& [key, value] : *values) {
        const Eigen::VectorXd t = Translation(type, value);
        out << key << "," << t[0] << "," << t[1] << "," << (t.size() > 2 ? t[2] : 0.0)
            << "\n";
      }
    }
  }
  return Status::Ok();
}

}  // namespace csslam
