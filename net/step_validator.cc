#include "net/step_validator.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_set>


namespace csslam {
namespace {

std::string Count(std::size_t n, const char* what) {
  return std::to_string(n) + " " + what;
}

std::string EdgeName(const Edge& edge) {
  return "edge " + std::to_string(edge.id) + " (" + std::to_string(edge.from) + "->" +
         std::to_string(edge.to) + ")";
}

const char* KindName(EdgeKind kind) {
  switch (kind) {
    case EdgeKind::kRelativePose: return "relative-pose";
    case EdgeKind::kPosePoint: return "pose-point";
    case EdgeKind::kPixel: return "pixel";
  }
  return "unknown";
}

}  // namespace

StepValidator::StepValidator(VariableType type, const StepLimits& limits)
    : type_(type), limits_(limits) {}

const StepValidator::VariableKind* StepValidator::Find(Key key, const KindMap& added) const {
  auto it = kinds_.find(key);
  if (it != kinds_.end()) return &it->second;
  it = added.find(key);
  return it != added.end() ? &it->second : nullptr;
}

Status StepValidator::CheckCoordinates(const Eigen::VectorXd& v, int size,
                                       bool quaternion_tail, const std::string& where) const {
  if (v.size() != size) {
    return Status::Error(where + ": " + Count(v.size(), "numbers") + ", expected " +
                         std::to_string(size));
  }
  const Status values = CheckCoordinateValues(v, where);
  if (!values.ok()) return values;
  if (quaternion_tail) {
    const double norm = v.tail<4>().norm();
    if (!(std::abs(norm - 1.0) <= limits_.quaternion_norm_tolerance)) {
      return Status::Error(where + ": quaternion of norm " + std::to_string(norm) +
                           ", not a unit quaternion");
    }
  }
  return Status::Ok();
}

Status StepValidator::CheckInformation(const Eigen::MatrixXd& information, int size,
                                       const std::string& where) const {
  if (information.rows() != size || information.cols() != size) {
    return Status::Error(where + ": " + std::to_string(information.rows()) + "x" +
                         std::to_string(information.cols()) + ", expected " +
                         std::to_string(size) + "x" + std::to_string(size));
  }
  return CheckInformationValues(information, where);
}

Status StepValidator::CheckVariables(const StepMessage& step, const std::string& where,
                                     KindMap* added) const {
  const std::size_t new_variables = step.new_poses.size() + step.new_landmarks.size();
  if (new_variables > static_cast<std::size_t>(limits_.max_new_variables)) {
    return Status::Error(where + ": " + Count(new_variables, "new variables") +
                         ", at most " + std::to_string(limits_.max_new_variables));
  }
  if (num_variables() + static_cast<std::int64_t>(new_variables) > limits_.max_variables) {
    return Status::Error(where + ": the session would hold " +
                         std::to_string(num_variables() + new_variables) +
                         " variables, at most " + std::to_string(limits_.max_variables));
  }
  if (step.file_values.size() != step.new_poses.size()) {
    return Status::Error(where + ": " + Count(step.new_poses.size(), "new poses") + " but " +
                         Count(step.file_values.size(), "file values"));
  }
  if (step.landmark_file_values.size() != step.new_landmarks.size()) {
    return Status::Error(where + ": " + Count(step.new_landmarks.size(), "new landmarks") +
                         " but " + Count(step.landmark_file_values.size(),
                                         "landmark file values"));
  }
  struct List {
    const std::vector<Key>& keys;
    const std::vector<Eigen::VectorXd>& values;
    const char* name;
    VariableKind kind;
    VariableType type;
  };
  const List lists[] = {
      {step.new_poses, step.file_values, "new_poses", VariableKind::kPose, type_},
      {step.new_landmarks, step.landmark_file_values, "new_landmarks",
       VariableKind::kLandmark, VariableType::kPoint3}};
  for (const List& list : lists) {
    for (std::size_t i = 0; i < list.keys.size(); ++i) {
      const Key key = list.keys[i];
      const std::string at = where + "." + list.name + "[" + std::to_string(i) + "] (key " +
                             std::to_string(key) + ")";
      if (kinds_.count(key) > 0) {
        return Status::Error(at + ": the session already has variable " +
                             std::to_string(key));
      }
      if (!added->emplace(key, list.kind).second) {
        return Status::Error(at + ": repeated in the step");
      }
      const char* values = list.kind == VariableKind::kPose ? ".file_values["
                                                            : ".landmark_file_values[";
      const Status s = CheckCoordinates(list.values[i], AmbientSize(list.type),
                                        list.type == VariableType::kPose3,
                                        where + values + std::to_string(i) + "]");
      if (!s.ok()) return s;
    }
  }
  if (!step.new_landmarks.empty() && !has_pose_ && step.new_poses.empty()) {
    return Status::Error(where + ".new_landmarks: landmarks before the session's first pose");
  }
  return Status::Ok();
}

Status StepValidator::CheckEdge(const Edge& edge, const KindMap& added,
                                const std::string& where) const {
  const std::string at = where + " " + EdgeName(edge);
  const bool observation = edge.kind != EdgeKind::kRelativePose;
  if (edge.kind != EdgeKind::kRelativePose && edge.kind != EdgeKind::kPosePoint &&
      edge.kind != EdgeKind::kPixel) {
    return Status::Error(at + ".kind: unknown");
  }
  if (edge.type != type_) {
    return Status::Error(at + ".type: " + VariableTypeName(edge.type) + ", the session's " +
                         "poses are " + VariableTypeName(type_));
  }
  if (observation && type_ != VariableType::kPose3) {
    return Status::Error(at + ".kind: a " + KindName(edge.kind) + " edge needs SE(3) poses");
  }
  if (edge.from == edge.to) return Status::Error(at + ": a self-loop");
  const struct {
    Key key;
    const char* name;
    VariableKind kind;
  } ends[] = {{edge.from, ".from", VariableKind::kPose},
              {edge.to, ".to", observation ? VariableKind::kLandmark : VariableKind::kPose}};
  for (const auto& end : ends) {
    const VariableKind* kind = Find(end.key, added);
    if (kind == nullptr) {
      return Status::Error(at + end.name + ": variable " + std::to_string(end.key) +
                           " neither exists nor is new in this step");
    }
    if (*kind != end.kind) {
      return Status::Error(at + end.name + ": variable " + std::to_string(end.key) +
                           " is a " + (*kind == VariableKind::kPose ? "pose" : "landmark") +
                           ", a " + KindName(edge.kind) + " edge needs a " +
                           (end.kind == VariableKind::kPose ? "pose" : "landmark"));
    }
  }
  Status s = CheckCoordinates(edge.measurement, MeasurementSize(edge),
                              edge.kind == EdgeKind::kRelativePose &&
                                  type_ == VariableType::kPose3,
                              at + ".measurement");
  if (!s.ok()) return s;
  s = CheckInformation(edge.information, ErrorSize(edge), at + ".information");
  if (!s.ok()) return s;
  if (!observation || edge.sensor_offset.size() != 0) {
    s = CheckCoordinates(edge.sensor_offset, observation ? 7 : 0, observation,
                         at + ".sensor_offset");
    if (!s.ok()) return s;
  }
  s = CheckCoordinates(edge.intrinsics, edge.kind == EdgeKind::kPixel ? 4 : 0, false,
                       at + ".intrinsics");
  if (!s.ok()) return s;
  if (edge.kind == EdgeKind::kPixel &&
      !(edge.intrinsics[0] > 0.0 && edge.intrinsics[1] > 0.0)) {
    return Status::Error(at + ".intrinsics: focal lengths must be positive");
  }
  return Status::Ok();
}

Status StepValidator::Check(const StepMessage& step) const {
  const std::string where = "step " + std::to_string(step.step);
  if (step.step < 0) return Status::Error(where + ".step: negative");
  if (step.edges.size() > static_cast<std::size_t>(limits_.max_edges)) {
    return Status::Error(where + ".edges: " + Count(step.edges.size(), "edges") +
                         ", at most " + std::to_string(limits_.max_edges));
  }
  if (step.held.size() > static_cast<std::size_t>(limits_.max_held)) {
    return Status::Error(where + ".held: " + Count(step.held.size(), "keys") +
                         ", at most " + std::to_string(limits_.max_held));
  }
  KindMap added;
  Status s = CheckVariables(step, where, &added);
  if (!s.ok()) return s;
  std::unordered_set<Key> observed;
  for (std::size_t i = 0; i < step.edges.size(); ++i) {
    s = CheckEdge(step.edges[i], added, where + ".edges[" + std::to_string(i) + "]");
    if (!s.ok()) return s;
    if (step.edges[i].kind != EdgeKind::kRelativePose) observed.insert(step.edges[i].to);
  }
  for (std::size_t i = 0; i < step.new_landmarks.size(); ++i) {
    if (observed.count(step.new_landmarks[i]) == 0) {
      return Status::Error(where + ".new_landmarks[" + std::to_string(i) + "] (key " +
                           std::to_string(step.new_landmarks[i]) +
                           "): no edge of the step observes it");
    }
  }
  for (std::size_t i = 0; i < step.held.size(); ++i) {
    if (Find(step.held[i], added) == nullptr &&
        !(foreign_held_ && foreign_held_(step.held[i]))) {
      return Status::Error(where + ".held[" + std::to_string(i) + "]: variable " +
                           std::to_string(step.held[i]) + " is not in the session");
    }
  }
  return Status::Ok();
}

void StepValidator::Accept(const StepMessage& step) {
  for (const Key key : step.new_poses) kinds_.emplace(key, VariableKind::kPose);
  for (const Key key : step.new_landmarks) kinds_.emplace(key, VariableKind::kLandmark);
  has_pose_ = has_pose_ || !step.new_poses.empty();
}

}  // namespace csslam
