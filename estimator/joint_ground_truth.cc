#include "estimator/joint_ground_truth.h"

#include <algorithm>
#include <chrono>
#include <set>

#include <glog/logging.h>

#include "datasets/pose_ops.h"
#include "datasets/step_stream.h"
#include "estimator/kept_system_solver.h"
#include "estimator/graph_problem.h"
#include "estimator/initial_values.h"

namespace csslam {

namespace {

// Device d's key k in the joint problem.
Key JointKey(int device, Key key) { return (static_cast<Key>(device) << 40) + key; }

}  // namespace

Status ComputeJointGroundTruth(const MultiDeviceGraph& graph,
                               const PseudoGroundTruthOptions& options,
                               std::vector<PseudoGroundTruth>* per_device) {
  CHECK(per_device != nullptr);
  per_device->clear();
  const int num_devices = static_cast<int>(graph.devices.size());
  if (num_devices == 0) return Status::Error("joint ground truth of no devices");
  if (options.poses_per_step < 1) return Status::Error("poses_per_step must be >= 1");
  std::string error;
  if (!options.solver.IsValid(&error)) return Status::Error(error);
  for (const PoseGraph& device : graph.devices) {
    if (device.NumPoses() == 0) return Status::Error("joint ground truth: every device needs poses");
  }
  const auto start = std::chrono::steady_clock::now();
  const VariableType type = graph.devices.front().pose_type();
  std::vector<std::vector<Step>> steps;
  int total = 0;
  for (const PoseGraph& device : graph.devices) {
    steps.push_back(MakeSteps(device, options.poses_per_step));
    total = std::max(total, static_cast<int>(steps.back().size()));
  }
  per_device->resize(num_devices);
  for (PseudoGroundTruth& truth : *per_device) {
    truth.poses_per_step = options.poses_per_step;
    truth.type = type;
  }
  GraphProblem problem;
  std::vector<int> component(num_devices);  // per device: its component's lowest device
  for (int d = 0; d < num_devices; ++d) component[d] = d;
  std::vector<Key> first(num_devices, -1);
  std::vector<bool> entered(graph.inter_device.size(), false);
  KeptSystemSolver solver(options.solver);
  for (int k = 0; k < total; ++k) {
    for (int d = 0; d < num_devices; ++d) {
      if (k >= static_cast<int>(steps[d].size())) continue;
      Step step = steps[d][k];
      for (Key& key : step.new_poses) key = JointKey(d, key);
      for (Key& key : step.new_landmarks) key = JointKey(d, key);
      for (Edge& edge : step.edges) {
        edge.from = JointKey(d, edge.from);
        edge.to = JointKey(d, edge.to);
      }
      // A device's file values are in its own frame: only its first pose takes one.
      const std::map<Key, Eigen::VectorXd> guesses = InitialGuesses(step, type, problem);
      for (const Key key : step.new_poses) {
        problem.AddVariable(key, type, guesses.at(key));
        if (first[d] < 0) {
          first[d] = key;
          problem.SetConstant(key, true);
        }
      }
      for (const Key key : step.new_landmarks) {
        problem.AddVariable(key, VariableType::kPoint3, guesses.at(key));
      }
      for (const Edge& edge : step.edges) problem.AddEdge(edge);
    }
    for (size_t e = 0; e < graph.inter_device.size(); ++e) {
      const InterDeviceEdge& inter = graph.inter_device[e];
      Edge edge = inter.edge;
      edge.from = JointKey(inter.from.device, inter.from.key);
      edge.to = JointKey(inter.to.device, inter.to.key);
      if (entered[e] || !problem.HasVariable(edge.from) || !problem.HasVariable(edge.to)) {
        continue;
      }
      entered[e] = true;
      const int a = component[inter.from.device];
      const int b = component[inter.to.device];
      if (a != b) {
        // Move the component of the larger lowest index so that the edge holds.
        const int moving = std::max(a, b);
        const bool to_moves = b == moving;
        const Key moved = to_moves ? edge.to : edge.from;
        const Eigen::VectorXd target =
            to_moves ? ComposePoses(type, problem.Value(edge.from), edge.measurement)
                     : ComposePoses(type, problem.Value(edge.to),
                                    InversePose(type, edge.measurement));
        const Eigen::VectorXd correction =
            ComposePoses(type, target, InversePose(type, problem.Value(moved)));
        for (const Key key : problem.Keys()) {
          if (component[static_cast<int>(key >> 40)] != moving) continue;
          problem.SetValue(key, MoveRigidly(type, problem.Type(key), correction,
                                            problem.Value(key)));
        }
        problem.SetConstant(first[moving], false);
        for (int d = 0; d < num_devices; ++d) {
          if (component[d] == moving) component[d] = std::min(a, b);
        }
      }
      problem.AddEdge(edge);
    }
    const KeptSystemSolverSummary summary = solver.Solve(&problem);
    if (!summary.usable) {
      return Status::Error("joint ground truth: step " + std::to_string(k) +
                           " failed: " + summary.termination);
    }
    for (int d = 0; d < num_devices; ++d) {
      if (k >= static_cast<int>(steps[d].size())) continue;
      const Eigen::VectorXd to_device = InversePose(type, problem.Value(first[d]));
      std::map<Key, Eigen::VectorXd> values;
      for (const Key key : steps[d][k].new_poses) {
        values[key] = ComposePoses(type, to_device, problem.Value(JointKey(d, key)));
      }
      (*per_device)[d].new_pose_values.push_back(std::move(values));
    }
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  for (int d = 0; d < num_devices; ++d) {
    const Eigen::VectorXd to_device = InversePose(type, problem.Value(first[d]));
    for (const auto& [key, vertex] : graph.devices[d].vertices) {
      const Key joint = JointKey(d, key);
      (*per_device)[d].final_values[key] =
          MoveRigidly(type, problem.Type(joint), to_device, problem.Value(joint));
    }
    (*per_device)[d].compute_time_s = seconds;
  }
  return Status::Ok();
}

}  // namespace csslam
