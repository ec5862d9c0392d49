#include "estimator/graph_problem.h"

#include <algorithm>
#include <atomic>
#include <memory>
#include <set>
#include <utility>

#include <ceres/ordered_groups.h>
#include <glog/logging.h>

#include "estimator/linear/blas_threads.h"
#include "factors/cost_functions.h"
#include "factors/pose_manifolds.h"

namespace csslam {

ceres::Solver::Options SparseSolverOptions(int max_iterations, double function_tolerance,
                                           double gradient_tolerance,
                                           double parameter_tolerance) {
  ceres::Solver::Options options;
  options.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  options.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  options.max_num_iterations = max_iterations;
  options.function_tolerance = function_tolerance;
  options.gradient_tolerance = gradient_tolerance;
  options.parameter_tolerance = parameter_tolerance;
  options.logging_type = ceres::SILENT;
  return options;
}

GraphProblem::GraphProblem()
    : pose2_manifold_(MakeManifold(VariableType::kPose2)),
      pose3_manifold_(MakeManifold(VariableType::kPose3)),
      instance_([] {
        static std::atomic<std::uint64_t> next{1};
        return next++;
      }()) {
  ceres::Problem::Options options;
  options.manifold_ownership = ceres::DO_NOT_TAKE_OWNERSHIP;
  options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  // Windows slide: variables come and go every step.
  options.enable_fast_removal = true;
  problem_ = std::make_unique<ceres::Problem>(options);
}

// The problem refers to the manifolds: destroy it first.
GraphProblem::~GraphProblem() { problem_.reset(); }

void GraphProblem::AddVariable(Key key, VariableType type, const Eigen::VectorXd& value) {
  CHECK(!HasVariable(key)) << "variable " << key << " added twice";
  CHECK_EQ(value.size(), AmbientSize(type)) << "variable " << key;
  Variable& variable = variables_[key];
  keys_.insert(std::lower_bound(keys_.begin(), keys_.end(), key), key);
  variable.type = type;
  variable.value = value;
  ++count_[static_cast<int>(type)];
  // Points are Euclidean: no manifold, Ceres' plain addition.
  ceres::Manifold* manifold = type == VariableType::kPose2   ? pose2_manifold_.get()
                              : type == VariableType::kPose3 ? pose3_manifold_.get()
                                                             : nullptr;
  problem_->AddParameterBlock(variable.value.data(), AmbientSize(type), manifold);
}

void GraphProblem::RemoveVariable(Key key) {
  auto it = variables_.find(key);
  CHECK(it != variables_.end()) << "no variable " << key;
  for (const FactorId id : std::vector<FactorId>(it->second.factors)) RemoveFactor(id);
  problem_->RemoveParameterBlock(it->second.value.data());
  --count_[static_cast<int>(it->second.type)];
  variables_.erase(it);
  keys_.erase(std::lower_bound(keys_.begin(), keys_.end(), key));
  ++reshapes_;
}

const GraphProblem::Variable& GraphProblem::VariableAt(Key key) const {
  auto it = variables_.find(key);
  CHECK(it != variables_.end()) << "no variable " << key;
  return it->second;
}

GraphProblem::Variable& GraphProblem::VariableAt(Key key) {
  return const_cast<Variable&>(std::as_const(*this).VariableAt(key));
}

const GraphProblem::Factor& GraphProblem::FactorAt(FactorId id) const {
  auto it = factors_.find(id);
  CHECK(it != factors_.end()) << "no factor " << id;
  return it->second;
}

VariableType GraphProblem::Type(Key key) const { return VariableAt(key).type; }

const Eigen::VectorXd& GraphProblem::Value(Key key) const { return VariableAt(key).value; }

void GraphProblem::SetValue(Key key, const Eigen::VectorXd& value) {
  Variable& variable = VariableAt(key);
  CHECK_EQ(value.size(), variable.value.size());
  variable.value = value;  // same size: no reallocation, Ceres' pointer stays valid
}

double* GraphProblem::MutableData(Key key) { return VariableAt(key).value.data(); }

GraphProblem::VariableView GraphProblem::ViewVariable(Key key) {
  Variable& variable = VariableAt(key);
  return VariableView{variable.type, variable.value.data(), variable.constant};
}

void GraphProblem::SetConstant(Key key, bool constant) {
  Variable& variable = VariableAt(key);
  if (variable.constant != constant) ++reshapes_;
  variable.constant = constant;
  double* data = variable.value.data();
  if (constant) {
    problem_->SetParameterBlockConstant(data);
  } else {
    problem_->SetParameterBlockVariable(data);
  }
}

bool GraphProblem::IsConstant(Key key) const { return VariableAt(key).constant; }

std::vector<Key> GraphProblem::Keys() const { return keys_; }

FactorId GraphProblem::AddFactor(ceres::CostFunction* cost, const std::vector<Key>& keys) {
  std::vector<double*> blocks;
  blocks.reserve(keys.size());
  for (const Key key : keys) blocks.push_back(MutableData(key));
  const FactorId id = next_factor_id_++;
  Factor& factor = factors_[id];
  factor_ids_.push_back(id);  // ids ascend
  factor.block = problem_->AddResidualBlock(cost, nullptr, blocks);
  factor.cost = cost;
  factor.keys = keys;
  for (const Key key : keys) variables_.at(key).factors.push_back(id);
  return id;
}

FactorId GraphProblem::AddEdge(const Edge& edge) {
  switch (edge.kind) {
    case EdgeKind::kRelativePose:
      return AddFactor(MakeRelativePoseCost(edge.type, edge.measurement, edge.information),
                       {edge.from, edge.to});
    case EdgeKind::kPosePoint:
      return AddFactor(MakePointObservationCost(edge.measurement, edge.information,
                                                edge.sensor_offset),
                       {edge.from, edge.to});
    case EdgeKind::kPixel:
      return AddFactor(MakePixelProjectionCost(edge.measurement, edge.information,
                                               edge.sensor_offset, edge.intrinsics),
                       {edge.from, edge.to});
  }
  LOG(FATAL) << "unknown edge kind";
  return -1;
}

void GraphProblem::RemoveFactor(FactorId id) {
  auto it = factors_.find(id);
  CHECK(it != factors_.end()) << "no factor " << id;
  problem_->RemoveResidualBlock(it->second.block);
  for (const Key key : it->second.keys) {
    std::vector<FactorId>& list = variables_.at(key).factors;
    list.erase(std::remove(list.begin(), list.end(), id), list.end());
  }
  factors_.erase(it);
  factor_ids_.erase(std::lower_bound(factor_ids_.begin(), factor_ids_.end(), id));
  ++reshapes_;
}

const std::vector<Key>& GraphProblem::FactorKeys(FactorId id) const {
  return FactorAt(id).keys;
}

GraphProblem::FactorView GraphProblem::ViewFactor(FactorId id) const {
  const Factor& factor = FactorAt(id);
  return FactorView{factor.cost, &factor.keys};
}

std::vector<FactorId> GraphProblem::FactorIds() const { return factor_ids_; }

std::vector<FactorId> GraphProblem::FactorsOf(Key key) const {
  return VariableAt(key).factors;
}

ceres::ResidualBlockId GraphProblem::ResidualBlock(FactorId id) const {
  return FactorAt(id).block;
}

const ceres::CostFunction* GraphProblem::CostFunction(FactorId id) const {
  return ViewFactor(id).cost;
}

double GraphProblem::Cost() const {
  double cost = 0.0;
  problem_->Evaluate(ceres::Problem::EvaluateOptions(), &cost, nullptr, nullptr, nullptr);
  return cost;
}

void GraphProblem::Solve(const ceres::Solver::Options& options,
                         ceres::Solver::Summary* summary) {
  UseCallerThreadForBlas();  // Ceres' CHOLMOD and dense solvers call BLAS
  if (options.linear_solver_type != ceres::SPARSE_NORMAL_CHOLESKY) {
    ceres::Solve(options, problem_.get(), summary);
    return;
  }
  // Landmarks that share no factor with another landmark are eliminated first (the
  // Schur complement of bundle adjustment): the sparse factorization then runs on the
  // poses alone. A landmark inside a dense prior with other landmarks stays with the
  // poses. Without landmarks nothing changes.
  auto ordering = std::make_shared<ceres::ParameterBlockOrdering>();
  std::set<Key> eliminated;
  for (auto& [key, variable] : variables_) {
    if (variable.type != VariableType::kPoint3 ||
        problem_->IsParameterBlockConstant(variable.value.data())) {
      continue;
    }
    bool independent = true;
    for (const FactorId id : variable.factors) {
      for (const Key other : factors_.at(id).keys) {
        if (other != key && (eliminated.count(other) > 0 ||
                             variables_.at(other).type == VariableType::kPoint3)) {
          independent = false;
        }
      }
    }
    if (independent && !variable.factors.empty()) {
      eliminated.insert(key);
      ordering->AddElementToGroup(variable.value.data(), 0);
    }
  }
  if (eliminated.empty()) {
    ceres::Solve(options, problem_.get(), summary);
    return;
  }
  for (auto& [key, variable] : variables_) {
    if (eliminated.count(key) == 0) ordering->AddElementToGroup(variable.value.data(), 1);
  }
  ceres::Solver::Options schur = options;
  schur.linear_solver_type = ceres::SPARSE_SCHUR;
  schur.linear_solver_ordering = ordering;
  ceres::Solve(schur, problem_.get(), summary);
}

}  // namespace csslam
