// step_log_throughput: the session logs' throughput and commit latency with N devices
// appending at once, each from its own thread as the server's sessions do (a step is
// acknowledged when Append returns): the file backend (--wal_dir, fsync always) and the
// PostgreSQL backend (--wal=postgresql://..., one connection per session), side by side.
//   step_log_throughput --devices=1,4,16 --steps=300 --dir=DIR --postgresql=URI
// Prints one line per backend and device count: steps/s over all devices, and the
// latency of one Append (p50, p99, max, ms). The steps are M3500's own (10 poses per
// step, as csslam_device sends them, about 2 kB each).
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gflags/gflags.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "net/postgres_step_log.h"
#include "net/step_log.h"
#include "offload/device.h"

DEFINE_string(devices, "1,4,16", "device counts to run, comma-separated");
DEFINE_int32(steps, 300, "steps appended per device");
DEFINE_string(dir, "", "file backend: a directory for the logs (\"\": not run)");
DEFINE_string(postgresql, "", "PostgreSQL backend: a libpq URI (\"\": not run)");
DEFINE_string(dataset, CSSLAM_DATA_DIR "/manhattan.g2o", "the steps' source");

namespace {

using Clock = std::chrono::steady_clock;

struct Figures {
  double steps_per_s = 0.0;
  double p50_ms = 0.0, p99_ms = 0.0, max_ms = 0.0;
  int errors = 0;
};

// Runs `devices` threads, each appending `steps` steps to the log `open(d)` gives.
template <typename Open>
Figures Run(int devices, const std::vector<csslam::StepMessage>& steps, Open open) {
  std::vector<std::unique_ptr<csslam::StepLog>> logs(devices);
  for (int d = 0; d < devices; ++d) logs[d] = open(d);
  std::vector<std::vector<double>> latency(devices);
  std::atomic<int> errors{0};
  const auto start = Clock::now();
  std::vector<std::thread> threads;
  for (int d = 0; d < devices; ++d) {
    threads.emplace_back([&, d] {
      for (const csslam::StepMessage& step : steps) {
        const auto t0 = Clock::now();
        if (logs[d] == nullptr || !logs[d]->Append(step).ok()) ++errors;
        latency[d].push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      }
    });
  }
  for (std::thread& t : threads) t.join();
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  std::vector<double> all;
  for (const auto& l : latency) all.insert(all.end(), l.begin(), l.end());
  std::sort(all.begin(), all.end());
  Figures f;
  f.steps_per_s = static_cast<double>(all.size()) / seconds;
  f.p50_ms = all[all.size() / 2];
  f.p99_ms = all[std::min(all.size() - 1, all.size() * 99 / 100)];
  f.max_ms = all.back();
  f.errors = errors;
  return f;
}

void Print(const char* backend, int devices, const Figures& f) {
  std::printf("%-10s devices %2d: %8.0f steps/s, commit p50 %6.2f ms, p99 %6.2f ms, max %7.2f ms%s\n",
              backend, devices, f.steps_per_s, f.p50_ms, f.p99_ms, f.max_ms,
              f.errors > 0 ? (", " + std::to_string(f.errors) + " ERRORS").c_str() : "");
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  gflags::ParseCommandLineFlags(&argc, &argv, true);
  csslam::PoseGraph graph;
  if (!csslam::ReadG2o(FLAGS_dataset, csslam::G2oReadOptions(), &graph).ok()) {
    std::fprintf(stderr, "step_log_throughput: cannot read %s\n", FLAGS_dataset.c_str());
    return 1;
  }
  csslam::DeviceOptions device_options;
  device_options.window_size = 300;
  csslam::Device device(csslam::VariableType::kPose2, device_options);
  std::vector<csslam::StepMessage> steps;
  for (const csslam::Step& step : csslam::MakeSteps(graph, 10)) {
    if (static_cast<int>(steps.size()) == FLAGS_steps) break;
    steps.push_back(device.AddStep(step));
  }
  std::vector<int> counts;
  std::stringstream list(FLAGS_devices);
  for (std::string item; std::getline(list, item, ',');) counts.push_back(std::stoi(item));
  std::unique_ptr<csslam::PostgresLogStore> store;
  if (!FLAGS_postgresql.empty()) {
    csslam::PostgresLogOptions options;
    options.conninfo = FLAGS_postgresql;
    const csslam::Status connected = csslam::PostgresLogStore::Connect(options, &store);
    if (!connected.ok()) {
      std::fprintf(stderr, "step_log_throughput: %s\n", connected.message().c_str());
      return 1;
    }
  }
  std::printf("%zu steps per device (%s, 10 poses each)\n", steps.size(), FLAGS_dataset.c_str());
  for (const int n : counts) {
    csslam::v1::LogHeader header;
    header.mutable_config()->set_config("temporal");
    if (!FLAGS_dir.empty()) {
      std::filesystem::create_directories(FLAGS_dir);
      Print("file", n, Run(n, steps, [&](int d) {
              header.set_device_id("bench-" + std::to_string(d));
              std::unique_ptr<csslam::StepLog> log;
              csslam::StepLog::Create(FLAGS_dir + "/bench-" + std::to_string(d) + ".wal", header,
                                      csslam::FsyncPolicy::kAlways, &log);
              return log;
            }));
    }
    if (store != nullptr) {
      Print("postgresql", n, Run(n, steps, [&](int d) {
              header.set_device_id("bench-" + std::to_string(d));
              std::unique_ptr<csslam::StepLog> log;
              bool busy = false;
              store->Create(header, &log, &busy);
              return log;
            }));
    }
  }
  return 0;
}
