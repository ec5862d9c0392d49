// Device's checks of what the server sends (summaries, loop-closure packages): each
// failure a Rejection with its reason's kind and a message naming what and where.

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include <Eigen/Cholesky>

#include "datasets/value_bounds.h"
#include "estimator/marginalization.h"
#include "offload/device.h"

namespace csslam {

const char* RejectionReasonName(RejectionReason reason) {
  switch (reason) {
    case RejectionReason::kNone: return "none";
    case RejectionReason::kStale: return "stale";
    case RejectionReason::kCovered: return "covered";
    case RejectionReason::kMalformed: return "malformed";
    case RejectionReason::kNonFinite: return "non-finite";
    case RejectionReason::kUnknownSeparator: return "unknown separator";
    case RejectionReason::kMissingSeparator: return "missing separator";
    case RejectionReason::kMissingVariable: return "missing variable";
    case RejectionReason::kNotPositiveSemiDefinite: return "not positive semi-definite";
    case RejectionReason::kDisconnected: return "disconnected";
    case RejectionReason::kUnexpected: return "unexpected";
  }
  return "unknown";
}

Rejection Device::ValidateValue(Key key, const Eigen::VectorXd& value) const {
  const VariableType type =
      problem_.HasVariable(key) ? problem_.Type(key) : TypeOfValue(value);
  if (value.size() != AmbientSize(type)) {
    return {RejectionReason::kMalformed, "malformed: value of size " + std::to_string(value.size()) + " for a " +
           VariableTypeName(type) + " variable"};
  }
  if (!value.allFinite()) return {RejectionReason::kNonFinite, "non-finite: value"};
  if (const Status bounded = CheckCoordinateValues(value, "value"); !bounded.ok()) {
    return {RejectionReason::kMalformed, "malformed: " + bounded.message()};
  }
  if (type == VariableType::kPose3 && std::abs(value.tail<4>().norm() - 1.0) > 1e-6) {
    return {RejectionReason::kMalformed, "malformed: non-unit quaternion"};
  }
  return {};
}

std::string Device::ValidateEdge(const Edge& edge) const {
  const std::string name = std::to_string(edge.from) + "->" + std::to_string(edge.to);
  if (edge.from == edge.to) return name + " is a self-loop";
  const bool observation = edge.kind != EdgeKind::kRelativePose;
  if (edge.type != type_ || (observation && type_ != VariableType::kPose3)) {
    return name + " is of another type";
  }
  if (edge.kind == EdgeKind::kPixel &&
      (edge.intrinsics.size() != 4 || !edge.intrinsics.allFinite() ||
       !(edge.intrinsics[0] > 0.0) || !(edge.intrinsics[1] > 0.0))) {
    return name + " has bad intrinsics";
  }
  if (observation && edge.sensor_offset.size() != 0 &&
      (edge.sensor_offset.size() != 7 || !edge.sensor_offset.allFinite() ||
       std::abs(edge.sensor_offset.tail<4>().norm() - 1.0) > 1e-6)) {
    return name + " has a bad sensor offset";
  }
  if (edge.measurement.size() != MeasurementSize(edge) || !edge.measurement.allFinite() ||
      edge.information.rows() != ErrorSize(edge) ||
      edge.information.cols() != ErrorSize(edge) || !edge.information.allFinite() ||
      !IsPositiveSemiDefinite(edge.information, options_.psd_tolerance) ||
      edge.information.diagonal().minCoeff() <= 0.0) {
    return name + " has bad sizes or information";
  }
  // The edge's cost takes Ω's Cholesky factor (factors/sqrt_information.h, a CHECK):
  // a singular Ω that is only semi-definite must be refused here.
  if (Eigen::LLT<Eigen::MatrixXd>(edge.information).info() != Eigen::Success) {
    return name + " has singular information";
  }
  // The bounds of the reader and the server's validator (datasets/value_bounds.h).
  if (const Status bounded = CheckEdgeValues(edge, "edge " + name); !bounded.ok()) {
    return bounded.message();
  }
  // A variable the device holds must have the type the edge's kind needs.
  for (const Key key : {edge.from, edge.to}) {
    if (!problem_.HasVariable(key)) continue;
    const bool landmark_end = observation && key == edge.to;
    if ((problem_.Type(key) == VariableType::kPoint3) != landmark_end) {
      return name + " joins variables of the wrong types";
    }
  }
  return "";
}

Rejection Device::ValidateMarginal(const LinearizedMarginal& m,
                                     const std::set<Key>& separators) const {
  if (m.keys.size() != m.types.size()) return {RejectionReason::kMalformed, "malformed: marginal keys and types differ"};
  if (std::set<Key>(m.keys.begin(), m.keys.end()).size() != m.keys.size()) {
    return {RejectionReason::kMalformed, "malformed: a marginal names a variable twice"};
  }
  int tangent = 0, ambient = 0;
  for (size_t i = 0; i < m.keys.size(); ++i) {
    if (separators.count(m.keys[i]) == 0) {
      return {RejectionReason::kUnknownSeparator, "unknown separator: marginal variable " + std::to_string(m.keys[i]) +
             " is not a separator"};
    }
    if (!IsDeviceType(m.types[i]) ||
        (problem_.HasVariable(m.keys[i]) && problem_.Type(m.keys[i]) != m.types[i])) {
      return {RejectionReason::kMalformed, "malformed: marginal variable " + std::to_string(m.keys[i]) +
             " of another type"};
    }
    tangent += TangentSize(m.types[i]);
    ambient += AmbientSize(m.types[i]);
  }
  if (m.information.rows() != tangent || m.information.cols() != tangent ||
      m.gradient.size() != tangent || m.linearization_point.size() != ambient) {
    return {RejectionReason::kMalformed, "malformed: marginal sizes do not match its variables"};
  }
  if (!m.information.allFinite() || !m.gradient.allFinite() ||
      !m.linearization_point.allFinite()) {
    return {RejectionReason::kNonFinite, "non-finite: marginal information or linear term"};
  }
  if (!IsPositiveSemiDefinite(m.information, options_.psd_tolerance)) {
    return {RejectionReason::kNotPositiveSemiDefinite, "not positive semi-definite: marginal information"};
  }
  return {};
}

Rejection Device::Validate(const SummaryMessage& summary) const {
  if (summary.server_step <= last_summary_step_) {
    return {RejectionReason::kStale, "stale: server step " + std::to_string(summary.server_step) +
           " is not newer than the applied " + std::to_string(last_summary_step_)};
  }
  if (summary.separators.size() != summary.separator_values.size()) {
    return {RejectionReason::kMalformed, "malformed: " + std::to_string(summary.separators.size()) + " separators but " +
           std::to_string(summary.separator_values.size()) + " values"};
  }
  if (summary.separators.empty()) return {RejectionReason::kMalformed, "malformed: no separators"};
  const std::set<Key> separators(summary.separators.begin(), summary.separators.end());
  if (separators.size() != summary.separators.size()) return {RejectionReason::kMalformed, "malformed: duplicate separator"};
  const std::set<Key> reloaded(summary.reloaded.begin(), summary.reloaded.end());
  // What the memory bound marginalized after the report the summary was built on can
  // come back (marginalized_at_) if all of it is older than the summary.
  bool can_take_back = true;
  for (const auto& [key, marginalized] : marginalized_at_) {
    if (marginalized.at_step > summary.server_step &&
        marginalized.arrival > summary.server_step) {
      can_take_back = false;
    }
  }
  std::set<Key> without_value;
  for (size_t i = 0; i < summary.separators.size(); ++i) {
    const Key key = summary.separators[i];
    const Eigen::VectorXd& value = summary.separator_values[i];
    if (value.size() == 0) {
      // A landmark the device holds keeps its own estimate (re-triangulated).
      if (!problem_.HasVariable(key) || problem_.Type(key) != VariableType::kPoint3 ||
          reloaded.count(key) > 0) {
        return {RejectionReason::kMissingSeparator,
                "missing separator: no value for " + std::to_string(key) +
                    ", which is not a landmark the device holds"};
      }
      without_value.insert(key);
      continue;
    }
    const Rejection bad = ValidateValue(key, value);
    if (!bad.ok()) return {bad.reason, bad.message + " (separator " + std::to_string(key) + ")"};
    // ... at this value, with the edges it lost.
    const auto marginalized = marginalized_at_.find(key);
    const bool restorable = can_take_back && marginalized != marginalized_at_.end() &&
                            marginalized->second.at_step > summary.server_step;
    if (!problem_.HasVariable(key) && reloaded.count(key) == 0 && !restorable) {
      return {RejectionReason::kMissingSeparator, "missing separator: " + std::to_string(key) +
             " is neither held by the device nor reloaded"};
    }
  }
  for (const Key key : reloaded) {
    if (separators.count(key) == 0) {
      return {RejectionReason::kMalformed, "malformed: reloaded variable " + std::to_string(key) + " is not a separator"};
    }
  }
  for (const Edge& edge : summary.reloaded_edges) {
    if (separators.count(edge.from) == 0 || separators.count(edge.to) == 0) {
      return {RejectionReason::kMalformed, "malformed: reloaded edge " + std::to_string(edge.from) + "->" +
             std::to_string(edge.to) + " leaves the separators"};
    }
    if (!edge.measurement.allFinite() || !edge.information.allFinite()) {
      return {RejectionReason::kNonFinite, "non-finite: reloaded edge " + std::to_string(edge.from) + "->" +
             std::to_string(edge.to)};
    }
    const std::string bad = ValidateEdge(edge);
    if (!bad.empty()) return {RejectionReason::kMalformed, "malformed: reloaded edge " + bad};
  }
  if (summary.kind == SummaryMessage::Kind::kMarginal) {
    Rejection problem = ValidateMarginal(summary.marginal, separators);
    for (size_t i = 0; problem.ok() && i < summary.sparse_priors.size(); ++i) {
      problem = ValidateMarginal(summary.sparse_priors[i], separators);
      if (!problem.ok()) problem.message += " (sparse prior " + std::to_string(i) + ")";
    }
    if (!problem.ok()) return problem;
    // The prior is linearized at the values sent: every variable it is on has one.
    std::vector<const LinearizedMarginal*> priors = {&summary.marginal};
    for (const LinearizedMarginal& piece : summary.sparse_priors) priors.push_back(&piece);
    for (const LinearizedMarginal* prior : priors) {
      for (const Key key : prior->keys) {
        if (without_value.count(key) > 0) {
          return {RejectionReason::kMalformed, "malformed: marginal variable " +
                                                   std::to_string(key) +
                                                   " has no separator value"};
        }
      }
    }
  }
  // The newest poses must hang on the separators, or the summary cannot anchor them
  // (spatial separators computed before the device moved on).
  std::vector<Key> newer;
  for (const auto& [key, step] : arrival_step_) {
    if (step > summary.server_step) newer.push_back(key);
  }
  if (!newer.empty()) {
    const std::set<Key> newer_set(newer.begin(), newer.end());
    bool tied = false;
    for (const auto& [id, held] : edges_) {
      const bool from_new = newer_set.count(held.from) > 0;
      const bool to_new = newer_set.count(held.to) > 0;
      if ((from_new && separators.count(held.to)) ||
          (to_new && separators.count(held.from))) {
        tied = true;
        break;
      }
    }
    if (!tied) {
      return {RejectionReason::kDisconnected, "disconnected: no factor ties the separators to the device's newest poses"};
    }
  }
  return {};
}

}  // namespace csslam
