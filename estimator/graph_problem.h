#ifndef CSSLAM_ESTIMATOR_GRAPH_PROBLEM_H_
#define CSSLAM_ESTIMATOR_GRAPH_PROBLEM_H_

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <ceres/problem.h>
#include <ceres/solver.h>
#include <Eigen/Core>

#include "datasets/pose_graph.h"

namespace csslam {

// Levenberg-Marquardt on sparse normal Cholesky (SuiteSparse/CHOLMOD), silent: the
// solver every csslam role uses, with its own iteration budget and tolerances.
ceres::Solver::Options SparseSolverOptions(int max_iterations, double function_tolerance,
                                           double gradient_tolerance,
                                           double parameter_tolerance);

// Identity of a factor inside a GraphProblem.
using FactorId = std::int64_t;

// A Ceres problem addressed by stable keys: variables are added, removed and read by
// Key, factors by FactorId. It owns the values, one manifold per variable type, and
// the cost functions. Server, device and batch solver all build on it.
class GraphProblem {
 public:
  GraphProblem();
  ~GraphProblem();
  GraphProblem(const GraphProblem&) = delete;
  GraphProblem& operator=(const GraphProblem&) = delete;

  // Variables.
  void AddVariable(Key key, VariableType type, const Eigen::VectorXd& value);
  // Removes the variable and every factor that touches it.
  void RemoveVariable(Key key);
  bool HasVariable(Key key) const { return variables_.count(key) > 0; }
  VariableType Type(Key key) const;
  const Eigen::VectorXd& Value(Key key) const;
  void SetValue(Key key, const Eigen::VectorXd& value);
  void SetConstant(Key key, bool constant);
  bool IsConstant(Key key) const;
  int NumVariables() const { return static_cast<int>(variables_.size()); }
  int NumVariables(VariableType type) const { return count_[static_cast<int>(type)]; }
  int NumPoses() const {
    return NumVariables(VariableType::kPose2) + NumVariables(VariableType::kPose3);
  }
  // What a solver reads of a variable, in one lookup (its setup visits every variable
  // of a window each solve).
  struct VariableView {
    VariableType type;
    double* data;
    bool constant;
  };
  VariableView ViewVariable(Key key);
  // Keys in ascending order.
  std::vector<Key> Keys() const;
  double* MutableData(Key key);

  // Factors. The problem takes ownership of `cost`.
  FactorId AddFactor(ceres::CostFunction* cost, const std::vector<Key>& keys);
  FactorId AddEdge(const Edge& edge);
  void RemoveFactor(FactorId id);
  bool HasFactor(FactorId id) const { return factors_.count(id) > 0; }
  const std::vector<Key>& FactorKeys(FactorId id) const;
  // A factor's cost function and keys, in one lookup.
  struct FactorView {
    const ceres::CostFunction* cost;
    const std::vector<Key>* keys;
  };
  FactorView ViewFactor(FactorId id) const;
  int NumFactors() const { return static_cast<int>(factors_.size()); }
  std::vector<FactorId> FactorIds() const;
  // Factors touching `key`.
  std::vector<FactorId> FactorsOf(Key key) const;

  // Changes other than additions (a variable or factor removed, a constness changed)
  // made to this problem, and an identity no other GraphProblem of the process has:
  // with the counts, they tell a solver that keeps a layout of the problem
  // (KeptSystemSolver) that it has only grown, without visiting it.
  std::uint64_t reshapes() const { return reshapes_; }
  std::uint64_t instance() const { return instance_; }

  // ½ Σ‖r‖² over all factors.
  double Cost() const;
  // Solves with `options` (linear solver etc. as the caller sets them).
  void Solve(const ceres::Solver::Options& options, ceres::Solver::Summary* summary);

  ceres::Problem& problem() { return *problem_; }
  ceres::ResidualBlockId ResidualBlock(FactorId id) const;
  const ceres::CostFunction* CostFunction(FactorId id) const;

 private:
  struct Variable {
    VariableType type;
    Eigen::VectorXd value;  // heap storage: its address is stable for Ceres
    std::vector<FactorId> factors;
    bool constant = false;  // as set in the Ceres problem (SetConstant only)
  };
  struct Factor {
    ceres::ResidualBlockId block;
    const ceres::CostFunction* cost;  // owned by the Ceres problem
    std::vector<Key> keys;
  };

  // The variable or factor, CHECK-failing with its key or id when there is none.
  Variable& VariableAt(Key key);
  const Variable& VariableAt(Key key) const;
  const Factor& FactorAt(FactorId id) const;

  std::unique_ptr<ceres::Manifold> pose2_manifold_;
  std::unique_ptr<ceres::Manifold> pose3_manifold_;
  std::unique_ptr<ceres::Problem> problem_;
  std::map<Key, Variable> variables_;
  std::map<FactorId, Factor> factors_;
  // Their keys and ids, ascending, kept with them: Keys() and FactorIds() copy these.
  // Why: walking the maps' nodes was 6% of a device step (a whole-window solve reads
  // both every step; bench/RESULTS.md, "One device path, 6th round").
  std::vector<Key> keys_;
  std::vector<FactorId> factor_ids_;
  int count_[3] = {0, 0, 0};  // variables per VariableType
  FactorId next_factor_id_ = 0;
  const std::uint64_t instance_;
  std::uint64_t reshapes_ = 0;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_GRAPH_PROBLEM_H_
