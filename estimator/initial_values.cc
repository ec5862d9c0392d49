#include "estimator/initial_values.h"

#include <optional>

#include "datasets/pose_ops.h"

namespace csslam {

std::map<Key, Eigen::VectorXd> InitialGuesses(
    const Step& step, VariableType type,
    const std::function<const Eigen::VectorXd*(Key)>& lookup) {
  std::map<Key, Eigen::VectorXd> guesses;
  auto known = [&](Key key) -> const Eigen::VectorXd* {
    auto it = guesses.find(key);
    return it != guesses.end() ? &it->second : lookup(key);
  };
  // Sweep until no new pose can be reached. Of the edges from a pose to known ones,
  // take the one to the most recent earlier pose: the odometry edge when there is one
  // (loop closures compose drift from far away).
  bool progress = true;
  while (progress) {
    progress = false;
    for (const Key key : step.new_poses) {
      if (guesses.count(key) > 0) continue;
      const Edge* best = nullptr;
      Key best_other = 0;
      for (const Edge& edge : step.edges) {
        if (edge.kind != EdgeKind::kRelativePose) continue;
        if (edge.from != key && edge.to != key) continue;
        const Key other = edge.from == key ? edge.to : edge.from;
        if (other == key || known(other) == nullptr) continue;
        // Rank: earlier poses by recency, then later ones.
        const bool better = best == nullptr ||
                            (other < key && (best_other > key || other > best_other)) ||
                            (other > key && best_other > key && other < best_other);
        if (better) {
          best = &edge;
          best_other = other;
        }
      }
      if (best == nullptr) continue;
      const Eigen::VectorXd& anchor = *known(best_other);
      guesses[key] = best->to == key
                         ? ComposePoses(type, anchor, best->measurement)
                         : ComposePoses(type, anchor, InversePose(type, best->measurement));
      progress = true;
    }
  }
  for (size_t i = 0; i < step.new_poses.size(); ++i) {
    if (guesses.count(step.new_poses[i]) == 0) {
      guesses[step.new_poses[i]] = step.file_values[i];
    }
  }
  // Landmarks: from their first 3D observation out of a guessed or known pose; a
  // pixel-only landmark keeps its file value, moved with its observer's guess.
  std::map<Key, Eigen::VectorXd> file_pose;
  for (size_t i = 0; i < step.new_poses.size(); ++i) {
    file_pose[step.new_poses[i]] = step.file_values[i];
  }
  for (size_t i = 0; i < step.new_landmarks.size(); ++i) {
    const Key key = step.new_landmarks[i];
    const Eigen::VectorXd& file_value = step.landmark_file_values[i];
    std::optional<Eigen::VectorXd> guess;
    for (const Edge& edge : step.edges) {
      if (edge.to != key || edge.kind == EdgeKind::kRelativePose) continue;
      const Eigen::VectorXd* pose = known(edge.from);
      if (pose == nullptr) continue;
      if (edge.kind == EdgeKind::kPosePoint) {
        guess = PointFromObservation(*pose, edge.sensor_offset, edge.measurement);
        break;
      }
      const auto file = file_pose.find(edge.from);
      if (!guess.has_value() && file != file_pose.end()) {
        guess = TransformPoint(ComposePoses(VariableType::kPose3, *pose,
                                            InversePose(VariableType::kPose3, file->second)),
                               file_value);
      }
    }
    guesses[key] = guess.has_value() ? *guess : file_value;
  }
  return guesses;
}

std::map<Key, Eigen::VectorXd> InitialGuesses(const Step& step, VariableType type,
                                              const GraphProblem& known) {
  return InitialGuesses(step, type, [&known](Key key) -> const Eigen::VectorXd* {
    return known.HasVariable(key) ? &known.Value(key) : nullptr;
  });
}

void AddStep(const Step& step, VariableType type, GraphProblem* problem) {
  const std::map<Key, Eigen::VectorXd> guesses = InitialGuesses(step, type, *problem);
  bool has_gauge = problem->NumPoses() > 0;
  for (const Key key : step.new_poses) {
    problem->AddVariable(key, type, guesses.at(key));
    if (!has_gauge) {
      problem->SetConstant(key, true);
      has_gauge = true;
    }
  }
  for (const Key key : step.new_landmarks) {
    problem->AddVariable(key, VariableType::kPoint3, guesses.at(key));
  }
  for (const Edge& edge : step.edges) problem->AddEdge(edge);
}

}  // namespace csslam
