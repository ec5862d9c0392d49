#include "offload/metrics.h"

#include <algorithm>
#include <cmath>

#include "datasets/pose_ops.h"

namespace csslam {

Statistic Statistic::Of(const std::vector<double>& values) {
  Statistic s;
  if (values.empty()) return s;
  double sum = 0.0, sum_sq = 0.0;
  for (const double v : values) {
    sum += v;
    sum_sq += v * v;
    s.max = std::max(s.max, v);
  }
  s.mean = sum / values.size();
  s.rmse = std::sqrt(sum_sq / values.size());
  std::vector<double> sorted = values;
  std::sort(sorted.begin(), sorted.end());
  const size_t index =
      std::min(sorted.size() - 1, static_cast<size_t>(std::ceil(0.99 * sorted.size())) - 1);
  s.p99 = sorted[index];
  return s;
}

RunMetrics ComputeMetrics(const SimulationResult& result, const std::vector<Step>& steps,
                          const PseudoGroundTruth& ground_truth) {
  RunMetrics m;
  const VariableType type = ground_truth.type;
  std::vector<double> translation, rotation, all_new, solve, apply, maintenance, variables;
  for (const StepRecord& record : result.steps) {
    const Step& step = steps[record.answer.step];
    const auto& truth = ground_truth.new_pose_values[record.answer.step];
    for (const Key key : step.new_poses) {
      const auto it = record.answer.new_poses.find(key);
      if (it == record.answer.new_poses.end()) continue;
      all_new.push_back(
          (Translation(type, it->second) - Translation(type, truth.at(key))).norm());
    }
    const Key newest = step.new_poses.back();
    const auto it = record.answer.new_poses.find(newest);
    if (it != record.answer.new_poses.end()) {
      StepError e;
      e.step = record.answer.step;
      e.newest = newest;
      e.device = it->second;
      e.ground_truth = truth.at(newest);
      e.translation_m = (Translation(type, e.device) - Translation(type, e.ground_truth)).norm();
      e.rotation_rad = RotationAngleBetween(type, e.ground_truth, e.device);
      e.solve_time_s = record.answer.solve_time_s;
      e.summary_apply_time_s = record.answer.summary_apply_time_s;
      e.maintenance_time_s = record.answer.maintenance_time_s;
      e.core_relinearizations = record.answer.core_relinearizations;
      e.kept_core_variables = record.answer.kept_core_variables;
      e.relinearization_time_s = record.answer.relinearization_time_s;
      e.dense_factorization_time_s = record.answer.dense_factorization_time_s;
      e.linear_solves = record.answer.window.iterations;
      e.factorizations = record.answer.window.factorizations;
      translation.push_back(e.translation_m);
      rotation.push_back(e.rotation_rad);
      m.per_step.push_back(std::move(e));
      ++m.steps_answered;
    }
    solve.push_back(record.answer.solve_time_s);
    // Only steps where a summary arrived: the rest apply nothing.
    if (record.summaries_applied_before > 0) apply.push_back(record.answer.summary_apply_time_s);
    maintenance.push_back(record.answer.maintenance_time_s);
    variables.push_back(record.answer.variables);
  }
  m.translation_error_m = Statistic::Of(translation);
  m.rotation_error_rad = Statistic::Of(rotation);
  m.translation_error_all_new_m = Statistic::Of(all_new);
  m.server_time_s = Statistic::Of(result.server_times_s);
  m.package_time_s = Statistic::Of(result.package_times_s);
  for (const std::int64_t f : result.summary_floats) {
    m.message_floats_total += f;
    m.message_floats_max = std::max(m.message_floats_max, f);
  }
  // Packages are amortized over the summaries, as the paper's +LC rows read.
  m.message_floats_total += result.summary_floats_packages;
  m.message_floats_mean = result.summary_floats.empty()
                              ? 0.0
                              : static_cast<double>(m.message_floats_total) /
                                    result.summary_floats.size();
  m.device_solve_time_s = Statistic::Of(solve);
  m.summary_apply_time_s = Statistic::Of(apply);
  m.device_maintenance_time_s = Statistic::Of(maintenance);
  m.device_variables = Statistic::Of(variables);
  m.summaries_sent = result.summaries_sent;
  m.packages_sent = result.packages_sent;
  m.packages_applied = result.packages_applied;
  m.summaries_applied = result.summaries_applied;
  m.summaries_rejected = result.summaries_rejected;
  m.rejection_reasons = result.rejection_reasons;
  m.max_device_bytes = result.max_device_bytes;
  return m;
}

}  // namespace csslam
