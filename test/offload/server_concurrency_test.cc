// Server::OnStep (the front end) on one thread while Server::RunCycle (the back end)
// runs on another: the front end does not wait for the cycle, its loop-closure
// packages are well formed and built from a finished cycle's estimate, and the back
// end ends with the same graph as when the two are called in turn. Outcomes only, no
// timings.

#include <atomic>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/marginalization.h"
#include "offload/device.h"
#include "offload/server.h"

namespace csslam {
namespace {

constexpr int kWindow = 50;
constexpr int kSteps = 120;

ServerOptions LoopClosureServer() {
  ServerOptions options;
  options.policy = SeparatorPolicy::kTemporal;
  options.separator_size = kWindow;
  options.early_loop_closure = true;
  return options;
}

// The device's messages for the first kSteps steps of M3500 (no summaries: the
// device's local marginalization keeps it at 4 W, so later steps close loops onto
// variables it no longer holds).
std::vector<StepMessage> Messages() {
  PoseGraph graph;
  const Status status = ReadG2o(std::string(CSSLAM_DATA_DIR) + "/manhattan.g2o",
                                G2oReadOptions(), &graph);
  EXPECT_TRUE(status.ok()) << status.message();
  const std::vector<Step> steps = MakeSteps(graph, 10);
  DeviceOptions options;
  options.window_size = kWindow;
  Device device(VariableType::kPose2, options);
  std::vector<StepMessage> messages;
  for (int k = 0; k < kSteps && k < static_cast<int>(steps.size()); ++k) {
    messages.push_back(device.AddStep(steps[k]));
  }
  return messages;
}

TEST(ServerConcurrencyTest, FrontEndRunsDuringCyclesAndBackEndEndsTheSame) {
  const std::vector<StepMessage> messages = Messages();
  ASSERT_EQ(static_cast<int>(messages.size()), kSteps);

  // In turn: front end, and a cycle every 5 steps.
  Server sequential(VariableType::kPose2, LoopClosureServer());
  int sequential_packages = 0;
  for (int k = 0; k < kSteps; ++k) {
    if (sequential.OnStep(messages[k]).has_value()) ++sequential_packages;
    if (k % 5 == 4) sequential.RunCycle();
  }
  sequential.RunCycle();
  ASSERT_GT(sequential_packages, 0) << "the data set must close loops onto the history";

  // Concurrently: the back end cycles on its own thread as long as steps come.
  Server server(VariableType::kPose2, LoopClosureServer());
  std::atomic<bool> in_cycle{false};
  std::atomic<bool> done{false};
  std::atomic<int> cycles{0};
  std::thread back_end([&] {
    while (!done.load() || server.HasPendingSteps()) {
      if (!server.HasPendingSteps()) {
        std::this_thread::yield();
        continue;
      }
      in_cycle.store(true);
      server.RunCycle();
      in_cycle.store(false);
      ++cycles;
    }
  });
  int overlapped = 0;  // OnStep calls that began and ended inside one cycle
  std::vector<std::pair<int, LoopClosurePackage>> packages;
  int finished = 0;
  for (int k = 0; k < kSteps; ++k) {
    const int cycles_before = cycles.load();
    const bool busy_before = in_cycle.load();
    std::optional<LoopClosurePackage> package = server.OnStep(messages[k]);
    if (busy_before && in_cycle.load() && cycles.load() == cycles_before) ++overlapped;
    if (package.has_value()) packages.emplace_back(k, std::move(*package));
    if (k % 5 == 4) {
      // As steps come at a rate: one more cycle has finished (its estimate reaches the
      // front end), and the next one, on the steps queued meanwhile, has started.
      while (cycles.load() <= finished) std::this_thread::yield();
      finished = cycles.load();
      while (!in_cycle.load() && server.HasPendingSteps()) std::this_thread::yield();
    }
  }
  done.store(true);
  back_end.join();

  EXPECT_GT(overlapped, 0) << "OnStep never returned while a cycle ran";
  EXPECT_GT(cycles.load(), 1);
  EXPECT_FALSE(packages.empty());
  const GraphProblem& final_problem = server.problem();
  for (const auto& [k, package] : packages) {
    EXPECT_EQ(package.step, messages[k].step);
    EXPECT_EQ(package.variables.size(), package.values.size());
    const std::set<Key> held(messages[k].held.begin(), messages[k].held.end());
    for (const Key key : package.variables) {
      EXPECT_EQ(held.count(key), 0u) << "a package variable the device holds";
      EXPECT_TRUE(final_problem.HasVariable(key));
    }
    for (const Eigen::VectorXd& value : package.values) EXPECT_TRUE(value.allFinite());
    for (const Edge& edge : package.edges) {
      EXPECT_TRUE(held.count(edge.from) == 0 || held.count(edge.to) == 0);
    }
    EXPECT_TRUE(package.prior.information.allFinite());
    EXPECT_TRUE(IsPositiveSemiDefinite(package.prior.information, 1e-8));
  }
  // The back end integrated exactly what the sequential one did.
  EXPECT_EQ(final_problem.Keys(), sequential.problem().Keys());
  EXPECT_EQ(final_problem.NumFactors(), sequential.problem().NumFactors());
  EXPECT_EQ(server.last_step(), sequential.last_step());
}

// The first step whose front end builds a loop-closure package, in turn with cycles
// every 5 steps as above; -1 if none.
int FirstPackageStep(const std::vector<StepMessage>& messages) {
  Server server(VariableType::kPose2, LoopClosureServer());
  for (int k = 0; k < static_cast<int>(messages.size()); ++k) {
    if (server.OnStep(messages[k]).has_value()) return k;
    if (k % 5 == 4) server.RunCycle();
  }
  return -1;
}

// A package is built from the last published cycle; once a published cycle has
// integrated its step (its summary is then on the way and covers the package), it is
// not built at all. RunCycle(publish = false) holds the estimate back until Publish().
TEST(ServerConcurrencyTest, PackageOfAStepACycleCoveredIsNotBuilt) {
  const std::vector<StepMessage> messages = Messages();
  const int k = FirstPackageStep(messages);
  ASSERT_GT(k, 5) << "the data set must close loops onto the history";
  Server server(VariableType::kPose2, LoopClosureServer());
  for (int i = 0; i < k; ++i) {
    server.Receive(messages[i]);
    if (i % 5 == 4) server.RunCycle();
  }
  server.RunCycle();
  server.Receive(messages[k]);
  // Integrated by a cycle that has not published: the front end still builds it.
  server.RunCycle(nullptr, /*publish=*/false);
  EXPECT_TRUE(server.LoopClosurePackageFor(messages[k]).has_value());
  EXPECT_EQ(server.covered_packages_skipped(), 0);
  server.Publish();
  EXPECT_FALSE(server.LoopClosurePackageFor(messages[k]).has_value());
  EXPECT_EQ(server.covered_packages_skipped(), 1);
}

}  // namespace
}  // namespace csslam
