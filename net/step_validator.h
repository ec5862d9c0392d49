#ifndef CSSLAM_NET_STEP_VALIDATOR_H_
#define CSSLAM_NET_STEP_VALIDATOR_H_

#include <cstdint>
#include <functional>
#include <utility>
#include <unordered_map>

#include "base/status.h"
#include "datasets/value_bounds.h"
#include "offload/messages.h"

namespace csslam {

// Bounds on one session's steps. The defaults are far beyond any real step (M3500
// steps carry 10 poses and ~15 edges) yet keep a hostile device from making the
// server allocate without limit or overflow its solver's squares.
struct StepLimits {
  int max_new_variables = 100000;  ///< new poses plus new landmarks of one step
  int max_edges = 1000000;         ///< edges of one step
  int max_held = 1000000;          ///< held keys of one step
  std::int64_t max_variables = 20000000;  ///< variables of the whole session
  // The bounds on the numbers themselves (coordinates, information) are the g2o
  // reader's too: datasets/value_bounds.h, one set for both.
  // |‖q‖ − 1| of any unit quaternion (the device's check on summaries).
  double quaternion_norm_tolerance = 1e-6;
};

// Server-side check of every decoded step of one session, before it reaches the
// Server: refuses (with an error naming the step, the field and the key or edge)
// anything Server::Receive would crash on or silently misread --
//   - counts above StepLimits; file values of the wrong count or size;
//   - a new pose or landmark that the session already has or that the step repeats;
//     a landmark before the session's first pose, or one no edge of its step observes;
//   - an edge of another VariableType than the session's, of a landmark kind in an
//     SE(2) session, a self-loop, or one naming a variable that neither exists nor is
//     new in the step, or one of the wrong kind (a pose where a landmark belongs);
//   - measurement, information, sensor offset or intrinsics of the wrong size for
//     the edge's kind; non-finite or absurdly large numbers; information that is not
//     symmetric positive definite; non-unit quaternions; non-positive focal lengths;
//   - held keys the session does not have after the step.
// The order and duplicates of steps are the Session's (it ignores a resend before
// asking). Memory: one entry per variable of the session.
class StepValidator {
 public:
  StepValidator(VariableType type, const StepLimits& limits);

  // Ok, or why `step` must be refused. Does not change the validator.
  Status Check(const StepMessage& step) const;
  // Records the step's new variables. Requires Check(step).ok().
  void Accept(const StepMessage& step);

  // A shared map's member (net/map_session.h) also holds other devices' poses, from
  // loop-closure packages, under keys it never names as its own: a held key the
  // session lacks is accepted when `accept(key)` says it is such a pose of the map.
  void AllowForeignHeld(std::function<bool(Key)> accept) { foreign_held_ = std::move(accept); }

  // Whether an accepted step brought `key` as a pose.
  bool HasPose(Key key) const {
    const auto it = kinds_.find(key);
    return it != kinds_.end() && it->second == VariableKind::kPose;
  }
  std::int64_t num_variables() const { return static_cast<std::int64_t>(kinds_.size()); }

 private:
  enum class VariableKind : std::uint8_t { kPose, kLandmark };
  using KindMap = std::unordered_map<Key, VariableKind>;

  Status CheckVariables(const StepMessage& step, const std::string& where,
                        KindMap* added) const;
  Status CheckEdge(const Edge& edge, const KindMap& added, const std::string& where) const;
  Status CheckInformation(const Eigen::MatrixXd& information, int size,
                          const std::string& where) const;
  Status CheckCoordinates(const Eigen::VectorXd& v, int size, bool quaternion_tail,
                          const std::string& where) const;
  const VariableKind* Find(Key key, const KindMap& added) const;

  const VariableType type_;
  const StepLimits limits_;
  KindMap kinds_;  // every variable of the session
  bool has_pose_ = false;
  std::function<bool(Key)> foreign_held_;
};

}  // namespace csslam

#endif  // CSSLAM_NET_STEP_VALIDATOR_H_
