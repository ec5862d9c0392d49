// csslam_device: the device role as its own process, replaying a dataset on a real
// clock against csslam_server over gRPC.

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>
#include <thread>

#include <gflags/gflags.h>
#include <glog/logging.h>

#include "apps/experiment_io.h"
#include "apps/flag_checks.h"
#include "apps/stream_flags.h"
#include "apps/output_file.h"
#include "apps/progress.h"
#include "apps/tool.h"
#include "datasets/multi_device.h"
#include "estimator/joint_ground_truth.h"
#include "net/admission.h"
#include "net/device_link.h"
#include "net/host_port.h"
#include "offload/configuration.h"
#include "offload/device_step.h"
#include "offload/metrics.h"

DEFINE_string(server, "127.0.0.1:50051",
              "HOST:PORT[,HOST:PORT...]: servers (PORT in [1, 65535], an IPv6 host in "
              "brackets); the device starts at hash(device_id) % N and fails over to the next");
DEFINE_string(device_id, "device", "this device's id (its session on the server)");
DEFINE_string(token, "", "this device's token (the server's --tokens_file line for --device_id)");
DEFINE_string(token_file, "",
              "read the token from this file's first line instead (a --token on the command "
              "line is visible to every user of the machine in ps)");
DEFINE_string(tls_ca, "",
              "PEM root certificates to verify the server with: connect over TLS "
              "(default: a plain channel)");
DEFINE_string(tls_server_name, "",
              "TLS: the name the server's certificate must carry (default: the host of "
              "--server)");
// Shared maps (docs/shared_maps.md, "On the network").
DEFINE_string(map, "",
              "join this shared map on the server (its --maps_file lists this device): each "
              "summary then carries every member's history; \"\": a session of its own");
DEFINE_string(map_reference, "",
              "score the answers against the joint reference of the split PREFIX "
              "(csslam_generate --kind=split --output=PREFIX: every device's steps and the "
              "inter-device edges; --dataset must be one of its PREFIX.device<i>.g2o) instead "
              "of --dataset's own pseudo ground truth");
DEFINE_string(config, "temporal",
              "fixed-lag, baseline, temporal or spatial (+s, +s:gp, +s:clt, +lc)");
DEFINE_double(connect_timeout_s, 1.0, "one connection attempt (s)");
DEFINE_double(keepalive_s, 0.5, "send a keepalive when nothing went up this long (s)");
DEFINE_double(stream_timeout_s, 5.0, "reconnect when the server is silent this long (s)");
DEFINE_int32(max_buffered_steps, 10000,
             "steps kept for a resend to a reconnected or restarted server");
DEFINE_string(output_json, "", "write the metrics and link statistics here (JSON contract)");
DEFINE_string(trajectory_dir, "",
              "write per-step CSV (DEVICE_ID_steps.csv, DEVICE_ID_link.csv), the server's "
              "times (DEVICE_ID_server_times.csv, for csslam_run --server_time=trace:) and TUM "
              "trajectories here");

namespace csslam {
namespace {

using SteadyClock = std::chrono::steady_clock;

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

// What the link looked like at each step (for the outage curve).
struct LinkStep {
  bool connected = false;
  int summaries_applied = 0;  ///< so far
  int last_summary_step = -1;
  double unix_time_s = 0.0;   ///< wall clock when the step was taken
  int durable_through = -1;   ///< the newest step the server had logged by then
};

struct DeviceCounters {
  std::vector<double> summary_ages_s;  ///< push of its server step -> arrival (real s)
  std::vector<double> package_ages_s;  ///< push of its step -> arrival (real s)
  int summaries_late = 0;     ///< rejected as stale (a newer one was applied)
  int packages_covered = 0;   ///< loop-closure packages a summary had overtaken
  int packages_rejected = 0;
  // The server's times in arrival order, for `csslam_run --server_time=trace:FILE`
  // (offload/server_time_trace.h): (true: a cycle, false: a package), step, seconds.
  struct ServerTime {
    bool cycle;
    int step;
    double seconds;
  };
  std::vector<ServerTime> server_times;
};

Status WriteServerTimesCsv(const std::string& dir, const DeviceCounters& counters,
                           const std::vector<StepRecord>& records) {
  const std::string path =
      (std::filesystem::path(dir) / (FLAGS_device_id + "_server_times.csv")).string();
  std::ostringstream csv;
  csv << std::setprecision(10) << "kind,step,seconds\n";
  for (const DeviceCounters::ServerTime& t : counters.server_times) {
    csv << (t.cycle ? "cycle," : "package,") << t.step << "," << t.seconds << "\n";
  }
  for (size_t k = 0; k < records.size(); ++k) {
    csv << "step," << k << "," << records[k].time_s << "\n";
  }
  return WriteOutputFile(path, csv.str());
}

nlohmann::ordered_json LinkJson(const LinkStats& s, const DeviceCounters& c,
                                const RunMetrics& m,
                                const std::vector<std::int64_t>& summary_floats_per_summary) {
  double summary_floats = 0.0;
  for (const std::int64_t f : summary_floats_per_summary) summary_floats += f;
  if (!summary_floats_per_summary.empty()) summary_floats /= summary_floats_per_summary.size();
  nlohmann::ordered_json json;
  json["bytes_up"] = static_cast<long long>(s.bytes_up);
  json["bytes_down"] = static_cast<long long>(s.bytes_down);
  json["summary_bytes_mean"] =
      s.summaries_received > 0 ? static_cast<double>(s.summary_bytes) / s.summaries_received
                               : 0.0;
  // The paper's count for the same summaries (packages excluded), to set the bytes
  // against: 8 per float plus keys and protobuf tags.
  json["summary_floats_mean"] = summary_floats;
  json["steps_pushed"] = s.steps_pushed;
  json["summary_age_s_mean"] = Statistic::Of(c.summary_ages_s).mean;
  json["summary_age_s_max"] = Statistic::Of(c.summary_ages_s).max;
  json["summary_age_s_min"] =
      c.summary_ages_s.empty()
          ? 0.0
          : *std::min_element(c.summary_ages_s.begin(), c.summary_ages_s.end());
  json["package_age_s_mean"] = Statistic::Of(c.package_ages_s).mean;
  json["package_age_s_max"] = Statistic::Of(c.package_ages_s).max;
  json["steps_sent"] = s.steps_sent;
  json["steps_resent"] = s.steps_resent;
  json["summaries_received"] = s.summaries_received;
  json["summaries_applied"] = m.summaries_applied;
  json["summaries_late"] = c.summaries_late;
  json["summaries_rejected"] = m.summaries_rejected - c.summaries_late;
  json["loop_closure_packages_received"] = s.packages_received;
  json["loop_closure_packages_covered"] = c.packages_covered;
  json["loop_closure_packages_rejected"] = c.packages_rejected;
  json["decode_errors"] = s.decode_errors;
  json["inbound_dropped"] = s.inbound_dropped;
  json["connections"] = s.connections;
  json["reconnects"] = s.reconnects;
  json["connect_failures"] = s.connect_failures;
  json["stream_timeouts"] = s.stream_timeouts;
  json["acked_through"] = s.acked_through;
  json["durable_through"] = s.durable_through;
  json["history_truncated"] = s.history_truncated;
  json["refused"] = s.refused;
  json["last_error"] = s.last_error;
  return json;
}

Status WriteDeviceJson(const std::string& path, const LoadedDataset& dataset,
                       const RunMetrics& metrics, const LinkStats& link,
                       const DeviceCounters& counters,
                       const std::vector<std::int64_t>& summary_floats) {
  nlohmann::ordered_json json = ExperimentJson(FLAGS_dataset, dataset, {{FLAGS_config, &metrics}});
  json["device_id"] = FLAGS_device_id;
  json["runtime"] = "network";
  json["map"] = FLAGS_map;
  json["map_reference"] = FLAGS_map_reference;
  json["link"] = LinkJson(link, counters, metrics, summary_floats);
  return WriteJsonFile(path, json);
}

Status WriteLinkCsv(const std::string& dir, const RunMetrics& metrics,
                    const std::vector<LinkStep>& link_steps,
                    const std::vector<StepRecord>& records) {
  const std::string path =
      (std::filesystem::path(dir) / (FLAGS_device_id + "_link.csv")).string();
  std::ostringstream csv;
  csv << std::setprecision(10)
      << "step,time_s,connected,summaries_applied,last_summary_step,translation_error_m,"
         "rotation_error_rad,unix_time_s,durable_through\n";
  for (const StepError& e : metrics.per_step) {
    const LinkStep& l = link_steps[e.step];
    csv << e.step << "," << records[e.step].time_s << "," << (l.connected ? 1 : 0) << ","
        << l.summaries_applied << "," << l.last_summary_step << "," << e.translation_m << ","
        << e.rotation_rad << "," << std::setprecision(16) << l.unix_time_s
        << std::setprecision(10) << "," << l.durable_through << "\n";
  }
  return WriteOutputFile(path, csv.str());
}

// --token, --tls_ca, --tls_server_name into the link's options; "" or what is wrong.
std::string SetUpAdmission(DeviceLinkOptions* options) {
  options->token = FLAGS_token;
  if (!FLAGS_token_file.empty()) {
    if (!FLAGS_token.empty()) return "give --token or --token_file, not both";
    std::ifstream in(FLAGS_token_file);
    if (!in) {
      return "--token_file: cannot read " + FLAGS_token_file + ": " + std::strerror(errno);
    }
    std::getline(in, options->token);
    while (!options->token.empty() && std::isspace(static_cast<unsigned char>(options->token.back()))) {
      options->token.pop_back();
    }
    if (!in || options->token.empty()) return "--token_file: no token in " + FLAGS_token_file;
  }
  options->tls_server_name = FLAGS_tls_server_name;
  if (!FLAGS_tls_ca.empty()) {
    std::ifstream in(FLAGS_tls_ca, std::ios::binary);
    std::ostringstream pem;
    pem << in.rdbuf();
    options->tls_ca_pem = pem.str();
    if (!in || options->tls_ca_pem.empty()) return "--tls_ca: cannot read " + FLAGS_tls_ca;
  } else if (!FLAGS_tls_server_name.empty()) {
    return "--tls_server_name needs --tls_ca";
  }
  if (!options->token.empty() && FLAGS_tls_ca.empty()) {
    for (const std::string& server : options->servers) {
      if (!IsLoopbackAddress(server)) {
        LOG(WARNING) << "csslam_device: the token travels unencrypted to " << server
                     << " (no --tls_ca): anyone on the path can read and reuse it";
      }
    }
  }
  return "";
}

int Run() {
  Configuration configuration;
  Status status = ParseConfiguration(FLAGS_config, &configuration);
  FlagChecks checks;
  checks.Require(status.ok(), "--config: " + status.message());
  CheckStreamFlags(&checks);
  checks.Real("connect_timeout_s", FLAGS_connect_timeout_s, 0.0, 3600.0, /*above_min=*/true)
      .Real("keepalive_s", FLAGS_keepalive_s, 0.0, 3600.0, /*above_min=*/true)
      .Real("stream_timeout_s", FLAGS_stream_timeout_s, 0.0, 3600.0, /*above_min=*/true)
      .Int("max_buffered_steps", FLAGS_max_buffered_steps, 1, 100000000)
      .OutputFile("output_json", FLAGS_output_json)
      .OutputDir("trajectory_dir", FLAGS_trajectory_dir);
  if (!FLAGS_map.empty()) {
    const std::string bad = CheckMapName(FLAGS_map);
    checks.Require(bad.empty(), "--" + bad);
    checks.Require(configuration.uses_server,
                   "--map: " + FLAGS_config + " runs without a server, so on no map");
  }
  int reference_device = -1;  // --dataset's index in --map_reference
  if (!FLAGS_map_reference.empty()) {
    std::error_code error;
    const auto dataset = std::filesystem::weakly_canonical(FLAGS_dataset, error);
    for (int d = 0; !error && reference_device < 0; ++d) {
      const std::string file = FLAGS_map_reference + ".device" + std::to_string(d) + ".g2o";
      if (!std::filesystem::exists(file, error)) break;
      if (std::filesystem::weakly_canonical(file, error) == dataset) reference_device = d;
    }
    checks.Require(reference_device >= 0,
                   "--map_reference: --dataset=" + FLAGS_dataset + " is none of " +
                       FLAGS_map_reference + ".device<i>.g2o");
  }
  if (!checks.ok()) return checks.Report();
  DeviceOptions device_options;
  device_options.mode = configuration.device_mode;
  device_options.window_size = FLAGS_separator_size;
  device_options.iterations_per_step = FLAGS_device_iterations;
  std::string error;
  if (!device_options.IsValid(&error)) return Fail(error, 2);

  // The link's flags are checked before the (possibly long) load of the dataset.
  DeviceLinkOptions link_options;
  if (configuration.uses_server) {
    link_options.servers = SplitCommas(FLAGS_server);
    if (link_options.servers.empty()) return Fail("--server: no HOST:PORT given", 2);
    for (const std::string& server : link_options.servers) {
      std::string host;
      int port = 0;
      const Status parsed = ParseHostPort(server, 1, &host, &port);
      if (!parsed.ok()) return Fail("--server: " + parsed.message(), 2);
    }
    link_options.device_id = FLAGS_device_id;
    link_options.map = FLAGS_map;
    link_options.config.config = FLAGS_config;
    link_options.config.separator_size = FLAGS_separator_size;
    link_options.config.server_iterations = FLAGS_server_iterations;
    link_options.config.server_function_tolerance = FLAGS_server_function_tolerance;
    link_options.connect_timeout_s = FLAGS_connect_timeout_s;
    link_options.keepalive_s = FLAGS_keepalive_s;
    link_options.stream_timeout_s = FLAGS_stream_timeout_s;
    link_options.max_buffered_steps = FLAGS_max_buffered_steps;
    if (!link_options.IsValid(&error)) return Fail("--server/--device_id: " + error, 2);
    error = SetUpAdmission(&link_options);
    if (!error.empty()) return Fail(error, 2);
  }

  LoadedDataset dataset;
  std::cerr << FLAGS_device_id << ": loading " << FLAGS_dataset
            << " and its pseudo ground truth...\n";
  status = LoadStreamFromFlags(&dataset);
  if (!status.ok()) return Fail(status.message(), 1);
  const VariableType type = dataset.graph.pose_type();

  std::unique_ptr<DeviceLink> link;
  if (configuration.uses_server) {
    link_options.config.type = type;
    link = std::make_unique<DeviceLink>(link_options);
    link->Start();
  }

  Device device(type, device_options);
  SimulationResult result;
  std::vector<LinkStep> link_steps;
  DeviceCounters counters;
  int last_summary_step = -1;
  const int total = static_cast<int>(dataset.steps.size());
  const auto start = SteadyClock::now();
  const auto at = [&](double virtual_s) {
    return start + std::chrono::duration_cast<SteadyClock::duration>(
                       std::chrono::duration<double>(virtual_s / FLAGS_realtime_factor));
  };
  Progress progress(FLAGS_device_id + " " + FLAGS_config, total, FLAGS_progress,
                    FLAGS_progress_period_s);
  bool refusal_reported = false;
  for (int k = 0; k < total; ++k) {
    // Steps come at a fixed rate whatever the link does; a device behind takes the
    // next step at once.
    std::this_thread::sleep_until(at(k * FLAGS_step_period_s));
    if (link && link->refused() && !refusal_reported) {
      // Every step is still answered (fixed-lag, as in an outage); the refusal is in
      // the JSON and the exit code, at the end.
      Progress::ClearLine();
      std::cerr << "csslam_device: " << link->stats().last_error << " (at step " << k
                << "; not retrying: answering alone, exit " << kExitRefused << " at the end)\n";
      refusal_reported = true;
    }
    const Step& step = dataset.steps[k];
    StepRecord record;
    record.time_s = std::chrono::duration<double>(SteadyClock::now() - start).count() *
                    FLAGS_realtime_factor;
    std::vector<int> summary_steps;  // the inbox's summaries' server steps, in order
    DeviceStepOutcome outcome = RunDeviceStep(
        step,
        [&](StepMessage up) {
          if (link) link->Push(up);
        },
        [&]() {
          DeviceInbox inbox;
          if (!link) return inbox;
          for (Inbound& in : link->TakeInbound()) {
            if (in.kind == Inbound::Kind::kSummary) {
              ++result.summaries_sent;
              result.summary_floats.push_back(in.summary.CountFloats());
              result.server_times_s.push_back(in.cycle_time_s);
              if (in.age_s >= 0.0) counters.summary_ages_s.push_back(in.age_s);
              counters.server_times.push_back({true, in.summary.server_step, in.cycle_time_s});
              summary_steps.push_back(in.summary.server_step);
              inbox.summaries.push_back(std::move(in.summary));
            } else if (in.kind == Inbound::Kind::kLoopClosure) {
              ++result.packages_sent;
              result.summary_floats_packages += in.package.CountFloats();
              if (in.age_s >= 0.0) counters.package_ages_s.push_back(in.age_s);
              counters.server_times.push_back({false, in.package.step, in.build_time_s});
              inbox.packages.push_back(std::move(in.package));
            }
          }
          return inbox;
        },
        &device);
    // The inbox's outcomes, in its order (its messages were moved into it).
    for (size_t i = 0; i < outcome.summaries.size(); ++i) {
      const SummaryOutcome& applied = outcome.summaries[i];
      if (applied.applied) {
        last_summary_step = summary_steps[i];
      } else if (applied.rejection == RejectionReason::kStale) {
        ++counters.summaries_late;
      }
    }
    for (const SummaryOutcome& applied : outcome.packages) {
      if (applied.applied) continue;
      if (applied.rejection == RejectionReason::kCovered) {
        ++counters.packages_covered;
      } else {
        ++counters.packages_rejected;
      }
    }
    record.summaries_applied_before = outcome.summaries_applied;
    record.answer = std::move(outcome.answer);
    result.max_device_bytes = std::max(result.max_device_bytes, device.EstimatorBytes());
    result.steps.push_back(std::move(record));
    link_steps.push_back(
        {link && link->connected(), device.summaries_applied(), last_summary_step,
         std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch())
             .count(),
         link ? link->stats().durable_through : -1});
    progress.Update(k + 1, std::string(link ? (link->connected() ? "online, " : "offline, ")
                                             : "") +
                               "summaries " + std::to_string(device.summaries_applied()));
  }
  progress.Finish();
  LinkStats link_stats;
  if (link) {
    link->Finish(5.0);  // bounded: a server that is gone costs at most this
    link_stats = link->stats();
  }
  if (reference_device >= 0) {
    // The joint reference (estimator/joint_ground_truth.h), as csslam_bench --devices;
    // after the replay, so that devices started together step together.
    G2oReadOptions read_options;
    read_options.repair_information = FLAGS_repair_information;
    MultiDeviceGraph split;
    status = ReadSplitFiles(FLAGS_map_reference, 0, read_options, &split);
    if (!status.ok()) return Fail("--map_reference: " + status.message(), 1);
    if (FLAGS_max_steps > 0) {
      KeepFirstPoses(static_cast<Key>(FLAGS_max_steps) * FLAGS_poses_per_step, &split);
    }
    std::cerr << FLAGS_device_id << ": computing the joint reference of " << split.devices.size()
              << " devices (" << FLAGS_map_reference << ")...\n";
    PseudoGroundTruthOptions truth_options;
    truth_options.poses_per_step = FLAGS_poses_per_step;
    std::vector<PseudoGroundTruth> truth;
    status = ComputeJointGroundTruth(split, truth_options, &truth);
    if (!status.ok()) return Fail("--map_reference: " + status.message(), 1);
    if (truth[reference_device].new_pose_values.size() != dataset.steps.size()) {
      return Fail("--map_reference: the reference has " +
                      std::to_string(truth[reference_device].new_pose_values.size()) +
                      " steps, --dataset " +
                      std::to_string(dataset.steps.size()),
                  1);
    }
    dataset.ground_truth = std::move(truth[reference_device]);
  }
  CollectFinalState(device, nullptr, &result);
  const RunMetrics metrics = ComputeMetrics(result, dataset.steps, dataset.ground_truth);
  std::printf("%-16s %s transl %.4f m  rot %.5f rad  server %.4f s  floats %.0f  "
              "applied %d rejected %d  bytes up %lld down %lld  reconnects %d\n",
              FLAGS_config.c_str(), FLAGS_device_id.c_str(), metrics.translation_error_m.mean,
              metrics.rotation_error_rad.mean, metrics.server_time_s.mean,
              metrics.message_floats_mean, metrics.summaries_applied,
              metrics.summaries_rejected, static_cast<long long>(link_stats.bytes_up),
              static_cast<long long>(link_stats.bytes_down), link_stats.reconnects);
  if (!link_stats.last_error.empty()) {
    std::cerr << FLAGS_device_id << ": last link error: " << link_stats.last_error << "\n";
  }
  if (!FLAGS_trajectory_dir.empty()) {
    status = WriteTrajectories(FLAGS_trajectory_dir, FLAGS_device_id, dataset,
                               FLAGS_step_period_s, metrics, result.server_estimate);
    if (status.ok()) status = WriteLinkCsv(FLAGS_trajectory_dir, metrics, link_steps,
                                           result.steps);
    if (status.ok()) {
      status = WriteServerTimesCsv(FLAGS_trajectory_dir, counters, result.steps);
    }
    if (!status.ok()) return Fail(status.message(), 1);
  }
  if (!FLAGS_output_json.empty()) {
    status = WriteDeviceJson(FLAGS_output_json, dataset, metrics, link_stats, counters,
                             result.summary_floats);
    if (!status.ok()) return Fail(status.message(), 1);
  }
  // Whenever the refusal came (before the first step or during the goodbye), the run
  // ends the same way: every step answered, the outputs written, exit 3.
  if (link_stats.refused) return Fail(link_stats.last_error, kExitRefused);
  return 0;
}

}  // namespace
}  // namespace csslam

int main(int argc, char** argv) {
  const int code = csslam::InitTool(
      "csslam_device",
      "the csslam device as its own process: replays a dataset on a real clock against\n"
      "csslam_server and answers every step from its own window whatever the link does.\n"
      "  csslam_device --server=127.0.0.1:50051 --device_id=d1 --config=temporal+s+lc\n"
      "A refusal (exit 3) has its reason on stderr and in the JSON; every step is still\n"
      "answered, alone. An unreachable server is not an error (the device runs alone).",
      &argc, &argv);
  if (code >= 0) return code;
  return csslam::Run();
}
