#ifndef CSSLAM_OFFLOAD_METRICS_H_
#define CSSLAM_OFFLOAD_METRICS_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "datasets/step_stream.h"
#include "estimator/pseudo_ground_truth.h"
#include "offload/simulation.h"

namespace csslam {

struct Statistic {
  double mean = 0.0;
  double rmse = 0.0;
  double max = 0.0;
  double p99 = 0.0;
  static Statistic Of(const std::vector<double>& values);
};

// Per step: the newest pose of the step, device against pseudo ground truth.
struct StepError {
  int step = 0;
  Key newest = 0;
  double translation_m = 0.0;
  double rotation_rad = 0.0;
  Eigen::VectorXd device;
  Eigen::VectorXd ground_truth;
  // The step's device cost (StepAnswer), for per-step timing plots.
  double solve_time_s = 0.0;
  double summary_apply_time_s = 0.0;
  double maintenance_time_s = 0.0;
  int core_relinearizations = 0;  ///< inside the step's solve (its answer's latency)
  int kept_core_variables = 0;
  double relinearization_time_s = 0.0;      ///< StepAnswer's
  double dense_factorization_time_s = 0.0;  ///< StepAnswer's
  int linear_solves = 0;
  int factorizations = 0;
};

// The metrics of docs/concepts.md for one run.
struct RunMetrics {
  std::vector<StepError> per_step;
  Statistic translation_error_m;
  Statistic rotation_error_rad;
  Statistic translation_error_all_new_m;  ///< over every new pose of every step
  Statistic server_time_s;
  Statistic package_time_s;  ///< the front end's wall time per loop-closure package
  double message_floats_mean = 0.0;       ///< all floats sent / summaries sent
  std::int64_t message_floats_total = 0;
  std::int64_t message_floats_max = 0;     ///< the largest summary (a full window)
  Statistic device_solve_time_s;
  Statistic summary_apply_time_s;       ///< over the steps at which summaries were applied
  Statistic device_maintenance_time_s;  ///< after-answer work, per step
  Statistic device_variables;
  int summaries_sent = 0;
  int packages_sent = 0;
  int packages_applied = 0;
  int summaries_applied = 0;
  int summaries_rejected = 0;
  std::map<std::string, int> rejection_reasons;
  int steps_answered = 0;
  std::int64_t max_device_bytes = 0;
};

RunMetrics ComputeMetrics(const SimulationResult& result, const std::vector<Step>& steps,
                          const PseudoGroundTruth& ground_truth);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_METRICS_H_
