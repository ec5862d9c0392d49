// Replaying a run's server times in the simulation (offload/server_time_trace.h): the
// file is read strictly, cycles take the traced durations, and a package takes its
// traced front-end time before it leaves (the front end is a server thread of its own,
// one package at a time). Outcomes on the virtual clock only, no wall-clock asserts.

#include <cstdio>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/step_stream.h"
#include "datasets/synthetic.h"
#include "offload/simulation.h"

namespace csslam {
namespace {

std::string WriteFile(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/" + name;
  std::ofstream(path) << text;
  return path;
}

TEST(ServerTimeTraceTest, ReadsCyclesInOrderAndPackagesByStep) {
  const std::string path = WriteFile(
      "trace_ok.csv",
      "kind,step,seconds\ncycle,3,0.5\npackage,4,0.25\ncycle,7,1e-3\nstep,0,0\nstep,1,0.03\n\n");
  ServerTimeTrace trace;
  const Status status = ReadServerTimeTrace(path, &trace);
  ASSERT_TRUE(status.ok()) << status.message();
  ASSERT_EQ(trace.cycle_s.size(), 2u);
  EXPECT_DOUBLE_EQ(trace.CycleTime(0), 0.5);  // the cycle through step 3 took steps 0-3
  EXPECT_DOUBLE_EQ(trace.CycleTime(3), 0.5);
  EXPECT_DOUBLE_EQ(trace.CycleTime(4), 1e-3);
  EXPECT_DOUBLE_EQ(trace.CycleTime(50), 1e-3);  // past the trace: its last cycle
  ASSERT_EQ(trace.package_s.size(), 1u);
  EXPECT_DOUBLE_EQ(trace.package_s.at(4), 0.25);
  EXPECT_EQ(trace.step_s, (std::map<int, double>{{0, 0.0}, {1, 0.03}}));
  EXPECT_FALSE(trace.empty());
}

TEST(ServerTimeTraceTest, RefusesBadLinesNamingFileAndLine) {
  const struct {
    const char* text;
    const char* what;
  } cases[] = {
      {"", "empty"},
      {"step,kind,seconds\n", ":1: expected the header"},
      {"kind,step,seconds\ncycle,1\n", ":2: expected 3 comma-separated fields"},
      {"kind,step,seconds\ncycle,1,0.1,9\n", ":2: expected 3"},
      {"kind,step,seconds\ncycle,x,0.1\n", ":2: step 'x'"},
      {"kind,step,seconds\ncycle,-1,0.1\n", ":2: step '-1'"},
      {"kind,step,seconds\ncycle,1,nan\n", ":2: seconds 'nan'"},
      {"kind,step,seconds\ncycle,1,-0.5\n", ":2: seconds '-0.5'"},
      {"kind,step,seconds\ncycle,1,1e300\n", ":2: seconds '1e300' is not a time in [0, 1e6] s"},
      {"kind,step,seconds\ncycle,1,0.1\nsummary,2,0.1\n", ":3: kind 'summary' is not cycle, package or step"},
  };
  int n = 0;
  for (const auto& c : cases) {
    const std::string path = WriteFile("trace_bad" + std::to_string(n++) + ".csv", c.text);
    ServerTimeTrace trace;
    const Status status = ReadServerTimeTrace(path, &trace);
    EXPECT_FALSE(status.ok()) << c.text;
    EXPECT_NE(status.message().find(path), std::string::npos) << status.message();
    EXPECT_NE(status.message().find(c.what), std::string::npos) << status.message();
  }
  ServerTimeTrace trace;
  EXPECT_FALSE(ReadServerTimeTrace(::testing::TempDir() + "/no_such_trace.csv", &trace).ok());
}

struct TracedRun {
  SimulationResult result;
  int steps = 0;
};

// A small loop-closing world, temporal with early loop closure.
TracedRun Simulate(const ServerTimeTrace& trace) {
  ManhattanOptions world;
  world.poses = 300;
  world.seed = 5;
  world.grid_size = 8;
  const PoseGraph graph = GenerateManhattan(world);
  const std::vector<Step> steps = MakeSteps(graph, 5);
  DeviceOptions device_options;
  device_options.window_size = 20;
  device_options.max_variables = 200;
  Device device(graph.pose_type(), device_options);
  ServerOptions server_options;
  server_options.separator_size = 20;
  server_options.early_loop_closure = true;
  Server server(graph.pose_type(), server_options);
  SimulationOptions options;
  options.trace = trace;
  TracedRun run;
  run.result = RunSimulation(steps, &device, &server, options, {});
  run.steps = static_cast<int>(steps.size());
  return run;
}

TEST(ServerTimeTraceTest, SimulationTakesTracedCycleAndPackageTimes) {
  // Steps every 40 ms (a device at half its 20 ms period), cycles of 0.1 s, and
  // packages that take no time: they reach the device.
  ServerTimeTrace quick;
  for (int s = 0; s < 1000; ++s) {
    quick.cycle_s[s] = 0.1;
    quick.step_s[s] = 0.04 * s;
  }
  for (int s = 0; s < 100; ++s) quick.package_s[s] = 0.0;
  const TracedRun fast = Simulate(quick);
  ASSERT_GE(fast.result.server_times_s.size(), 5u);
  for (const double t : fast.result.server_times_s) EXPECT_DOUBLE_EQ(t, 0.1);
  for (int k = 0; k < fast.steps; ++k) EXPECT_DOUBLE_EQ(fast.result.steps[k].time_s, 0.04 * k);
  // About one cycle per 0.1 s of the stream.
  EXPECT_NEAR(static_cast<double>(fast.result.server_times_s.size()),
              fast.steps * 0.04 / 0.1, 3.0);
  ASSERT_GT(fast.result.packages_sent, 0) << "the world must close loops onto the history";
  EXPECT_GT(fast.result.packages_applied, 0);

  // The same with packages of 100 s each: the first one leaves 100 s after its step,
  // past the end of the stream, and the front end is busy until then.
  ServerTimeTrace slow_packages = quick;
  for (auto& [step, seconds] : slow_packages.package_s) seconds = 100.0;
  const TracedRun slow = Simulate(slow_packages);
  EXPECT_EQ(slow.result.packages_sent, 1);
  EXPECT_EQ(slow.result.packages_applied, 0);
  EXPECT_EQ(slow.result.server_times_s.size(), fast.result.server_times_s.size());
}

}  // namespace
}  // namespace csslam
