#ifndef CSSLAM_OFFLOAD_SERVER_H_
#define CSSLAM_OFFLOAD_SERVER_H_

#include <deque>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "datasets/status.h"
#include "estimator/graph_problem.h"
#include "offload/messages.h"
#include "offload/separators.h"

namespace csslam {

struct ServerOptions {
  SeparatorPolicy policy = SeparatorPolicy::kTemporal;
  SummaryMessage::Kind summary_kind = SummaryMessage::Kind::kMarginal;
  // Sparsify the marginal (+s): none, Global Priors or Chow-Liu tree.
  enum class Sparsification { kNone, kGlobalPriors, kChowLiuTree };
  Sparsification sparsification = Sparsification::kNone;
  bool early_loop_closure = false;  ///< +lc: front-end loop-closure packages
  // Keep the linear term of P(Θlc | Zh) (its mean) instead of centring it at the
  // server's estimate of Θlc.
  bool loop_closure_prior_linear_term = false;
  int separator_size = 300;    ///< W
  int max_iterations = 20;     ///< Levenberg-Marquardt iterations per cycle
  double function_tolerance = 1e-10;
  // Ablation only: drop the marginal's linear term g (a prior centred at x̄ then
  // counts the separator and new factors' pull twice; DESIGN.md, "Summaries").
  bool include_linear_term = true;
  // Ablation: sparsified pieces without linear terms (centred at x̄) rather than
  // with the marginal's gradient.
  bool sparse_linear_term = true;

  bool IsValid(std::string* error) const;
};

struct ServerCycleSummary {
  int steps_integrated = 0;
  int server_step = -1;
  int iterations = 0;
  double final_cost = 0.0;
  int boundary_size = 0;
  std::string error;  ///< why no summary was produced, if so
};

// The server role: the full-history problem, grown in place and re-solved
// warm-started each back-end cycle, and the summaries for one device.
class Server {
 public:
  Server(VariableType type, const ServerOptions& options);

  // The front end: caches a step until the next cycle and, with early loop closure,
  // returns at once the package of its factors that touch variables the device does
  // not hold (none when there are no such factors or their prior cannot be formed).
  std::optional<LoopClosurePackage> OnStep(const StepMessage& step);
  bool HasPendingSteps() const { return !pending_.empty(); }
  // One back-end cycle: integrate the cached steps, solve, summarize. Returns no
  // summary when nothing was integrated or the marginal failed (see `cycle`).
  std::optional<SummaryMessage> RunCycle(ServerCycleSummary* cycle = nullptr);

  const GraphProblem& problem() const { return problem_; }
  int last_step() const { return last_step_; }

 private:
  // Θh, the historic variables (those not in `on_device`, in arrival order), the
  // factors Zh that touch them, and every variable those factors touch.
  struct History {
    std::vector<Key> variables;
    std::vector<FactorId> factors;  // ascending
    std::set<Key> touched;
  };
  History HistoryOutside(const std::set<Key>& on_device) const;
  void Integrate(const StepMessage& step);
  Status Summarize(SummaryMessage* summary, ServerCycleSummary* cycle);
  std::optional<LoopClosurePackage> MakeLoopClosurePackage(const StepMessage& step);

  const VariableType type_;
  const ServerOptions options_;
  GraphProblem problem_;
  std::deque<StepMessage> pending_;
  std::vector<Key> arrival_order_;
  std::map<Key, int> arrival_step_;
  std::map<FactorId, Edge> edges_;  // measurement of every factor, for reloads
  std::set<Key> device_held_;  // the device's variables as the server models them
  std::set<Key> last_separators_;
  int last_summary_step_ = -1;
  int last_step_ = -1;
};

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SERVER_H_
