#ifndef CSSLAM_OFFLOAD_MESSAGES_H_
#define CSSLAM_OFFLOAD_MESSAGES_H_

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "datasets/pose_graph.h"
#include "estimator/linearized_marginal.h"

namespace csslam {

// Everything that crosses the link between device and server. Plain value types,
// shared by both sides (the device library includes no server code).

// Device -> server: one step of measurements, forwarded whole, plus the variables the
// device holds (so the server knows which separators need reloading).
struct StepMessage {
  int step = 0;
  std::vector<Key> new_poses;
  std::vector<Edge> edges;
  std::vector<Eigen::VectorXd> file_values;  // fallback initial guesses
  std::vector<Key> new_landmarks;            // first observed in this step
  std::vector<Eigen::VectorXd> landmark_file_values;
  std::vector<Key> held;                     // device variables after this step
};

// Server -> device: the summary of the history at server step `server_step`.
struct SummaryMessage {
  enum class Kind { kBaseline, kMarginal };
  Kind kind = Kind::kMarginal;
  int server_step = -1;  // the last step the server had integrated
  std::vector<Key> separators;
  // The server's estimate, per separator; empty for a landmark the device holds that
  // no historic factor touches (not in the marginal): the device keeps its own estimate
  // of it, re-triangulated from the observations it holds.
  std::vector<Eigen::VectorXd> separator_values;
  // The dense marginal P(Θs | Zh) on the boundary B ⊆ separators (kMarginal).
  LinearizedMarginal marginal;
  // Or, sparsified (+s), small pieces of one or two separators each whose sum stands
  // for the marginal (estimator/sparsification.h); `marginal` is then empty.
  std::vector<LinearizedMarginal> sparse_priors;
  // Separators the device does not hold (spatial), with the factors among the
  // separators that touch them.
  std::vector<Key> reloaded;
  std::vector<Edge> reloaded_edges;

  // Numbers carried, keys excluded (the paper's message size).
  std::int64_t CountFloats() const;
};

// Server -> device, sent by the server's front end as soon as a step brings factors
// that touch variables the device does not hold (loop closures), before its back end
// optimizes: the factors, the server's estimates of those variables Θlc, and their
// prior P(Θlc | Zh) (covariance with the separators ignored).
struct LoopClosurePackage {
  int step = -1;  // the step that brought the factors
  std::vector<Edge> edges;
  std::vector<Key> variables;  // Θlc
  std::vector<Eigen::VectorXd> values;
  LinearizedMarginal prior;
  // Or, sparsified (+s, as the summaries), pieces whose sum stands for the prior;
  // `prior` is then empty.
  std::vector<LinearizedMarginal> sparse_priors;

  std::int64_t CountFloats() const;
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_MESSAGES_H_
