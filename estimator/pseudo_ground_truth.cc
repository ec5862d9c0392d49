#include "estimator/pseudo_ground_truth.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include <glog/logging.h>

#include "datasets/g2o_io.h"
#include "datasets/step_stream.h"
#include "estimator/initial_values.h"

namespace csslam {
namespace {

// 2: solved by KeptSystemSolver (1: Ceres).
constexpr int kCacheFormatVersion = 2;

std::uint64_t Fnv1a(const std::string& text) {
  std::uint64_t hash = 1469598103934665603ull;
  for (const unsigned char c : text) {
    hash ^= c;
    hash *= 1099511628211ull;
  }
  return hash;
}

std::string CachePath(const PoseGraph& graph, const PseudoGroundTruthOptions& options) {
  return (std::filesystem::path(options.cache_dir) /
          ("pgt-" + PseudoGroundTruthCacheKey(graph, options) + ".txt"))
      .string();
}

// Cache file: a header line, then "step key v0 v1 ..." per new pose, then
// "final key v0 ..." per pose. Any mismatch means "recompute", never an error.
bool LoadCache(const std::string& path, const PoseGraph& graph, int poses_per_step,
               PseudoGroundTruth* result) {
  std::ifstream in(path);
  if (!in) return false;
  std::string magic;
  int version = 0, n = 0;
  size_t num_steps = 0;
  in >> magic >> version >> n >> num_steps;
  if (!in || magic != "csslam-pgt" || version != kCacheFormatVersion ||
      n != poses_per_step) {
    return false;
  }
  const VariableType type = graph.pose_type();
  const int size = AmbientSize(type);
  result->poses_per_step = n;
  result->type = type;
  result->new_pose_values.assign(num_steps, {});
  result->final_values.clear();
  std::string tag;
  while (in >> tag) {
    Key key;
    Eigen::VectorXd value(size);
    long step = -1;
    if (tag == "step") {
      in >> step;
      if (step < 0 || static_cast<size_t>(step) >= num_steps) return false;
    } else if (tag != "final") {
      return false;
    }
    in >> key;
    if (!in || graph.vertices.count(key) == 0) return false;
    // Landmarks (final values only) have their own size.
    value.resize(tag == "step" ? size : AmbientSize(graph.vertices.at(key).type));
    for (int i = 0; i < value.size(); ++i) in >> value[i];
    if (!in) return false;
    if (tag == "step") {
      result->new_pose_values[step][key] = value;
    } else {
      result->final_values[key] = value;
    }
  }
  return result->final_values.size() == graph.vertices.size();
}

void SaveCache(const std::string& path, const PseudoGroundTruth& result) {
  std::error_code ec;
  std::filesystem::create_directories(std::filesystem::path(path).parent_path(), ec);
  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) {
      LOG(WARNING) << "cannot write pseudo-ground-truth cache " << tmp;
      return;
    }
    out << std::setprecision(17);
    out << "csslam-pgt " << kCacheFormatVersion << " " << result.poses_per_step << " "
        << result.new_pose_values.size() << "\n";
    for (size_t k = 0; k < result.new_pose_values.size(); ++k) {
      for (const auto& [key, value] : result.new_pose_values[k]) {
        out << "step " << k << " " << key;
        for (int i = 0; i < value.size(); ++i) out << " " << value[i];
        out << "\n";
      }
    }
    for (const auto& [key, value] : result.final_values) {
      out << "final " << key;
      for (int i = 0; i < value.size(); ++i) out << " " << value[i];
      out << "\n";
    }
  }
  // Atomic publish: a concurrent reader sees the old file or the whole new one.
  std::filesystem::rename(tmp, path, ec);
  if (ec) LOG(WARNING) << "cannot publish cache " << path << ": " << ec.message();
}

}  // namespace

std::string PseudoGroundTruthCacheKey(const PoseGraph& graph,
                                      const PseudoGroundTruthOptions& options) {
  std::ostringstream key_text;
  key_text << std::setprecision(17) << G2oToString(graph) << "|n=" << options.poses_per_step
           << "|ft=" << options.solver.function_tolerance
           << "|gt=" << options.solver.gradient_tolerance
           << "|pt=" << options.solver.parameter_tolerance
           << "|it=" << options.solver.max_iterations
           << "|tr=" << options.solver.initial_trust_region_radius
           << "|v=" << kCacheFormatVersion;
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx",
                static_cast<unsigned long long>(Fnv1a(key_text.str())));
  return hex;
}

Status ComputePseudoGroundTruth(const PoseGraph& graph,
                                const PseudoGroundTruthOptions& options,
                                PseudoGroundTruth* result) {
  if (graph.vertices.empty()) return Status::Error("pseudo ground truth of an empty graph");
  if (options.poses_per_step < 1) return Status::Error("poses_per_step must be >= 1");
  std::string error;
  if (!options.solver.IsValid(&error)) return Status::Error(error);
  std::string path;
  if (!options.cache_dir.empty()) {
    path = CachePath(graph, options);
    if (LoadCache(path, graph, options.poses_per_step, result)) {
      result->from_cache = true;
      result->compute_time_s = 0.0;
      return Status::Ok();
    }
  }
  const auto start = std::chrono::steady_clock::now();
  const VariableType type = graph.pose_type();
  const std::vector<Step> steps = MakeSteps(graph, options.poses_per_step);
  *result = PseudoGroundTruth();
  result->poses_per_step = options.poses_per_step;
  result->type = type;
  GraphProblem problem;
  KeptSystemSolver solver(options.solver);
  for (const Step& step : steps) {
    AddStep(step, type, &problem);
    for (const Key key : step.new_poses) {
      if (graph.fixed.count(key) > 0) problem.SetConstant(key, true);
    }
    const KeptSystemSolverSummary summary = solver.Solve(&problem);
    if (!summary.usable) {
      return Status::Error("pseudo ground truth: step " + std::to_string(step.index) +
                           " failed: " + summary.termination);
    }
    VLOG(1) << "pseudo ground truth step " << step.index << ": " << summary.iterations
            << " iterations, " << summary.factorizations << " factorizations, "
            << summary.total_time_s << " s (" << summary.termination << ")";
    std::map<Key, Eigen::VectorXd> values;
    for (const Key key : step.new_poses) values[key] = problem.Value(key);
    result->new_pose_values.push_back(std::move(values));
  }
  for (const auto& [key, vertex] : graph.vertices) {
    result->final_values[key] = problem.Value(key);
  }
  result->compute_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!path.empty()) SaveCache(path, *result);
  return Status::Ok();
}

}  // namespace csslam
