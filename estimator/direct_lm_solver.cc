#include "estimator/direct_lm_solver.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>
#include <unordered_set>

#include <ceres/cost_function.h>
#include <ceres/manifold.h>
#include <glog/logging.h>
#include <suitesparse/cholmod.h>

#include "estimator/cholmod_views.h"
#include "factors/pose_manifolds.h"

namespace csslam {
namespace {

using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// One variable's block (ambient at most 7: SE(3)); on the stack, as the per-pair
// products are in every linearization.
using SmallMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 7, 7>;
using SmallRowMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor, 7, 7>;
// Above this many tangent columns a factor's JᵀJ is formed by a rank update (upper
// triangle only, half the flops): the dense square-root prior of a whole-window solve.
constexpr int kRankUpdateColumns = 12;

// Ceres' trust-region constants (TrustRegionMinimizer / LevenbergMarquardtStrategy).
constexpr double kMinDiagonal = 1e-6;
constexpr double kMaxDiagonal = 1e32;
constexpr double kMaxRadius = 1e16;
constexpr double kMinRelativeDecrease = 1e-3;

}  // namespace

struct DirectLmSolver::Workspace {
  Workspace() {
    cholmod_start(&common);
    common.print = 0;
    common.nmethods = 1;  // AMD only: the systems are small
    common.method[0].ordering = CHOLMOD_AMD;
    // Simplicial always: CHOLMOD's automatic choice goes supernodal on the dense prior
    // block, whose small BLAS calls cost here several times the simplicial
    // factorization (1.4 against 0.3 ms on M3500's live solves).
    common.supernodal = CHOLMOD_SIMPLICIAL;
    for (const VariableType type :
         {VariableType::kPose2, VariableType::kPose3, VariableType::kPoint3}) {
      manifolds[static_cast<int>(type)] = MakeManifold(type);
    }
  }
  ~Workspace() { cholmod_finish(&common); }
  cholmod_common common;
  std::unique_ptr<ceres::Manifold> manifolds[3];
};

DirectLmSolver::DirectLmSolver() : workspace_(std::make_unique<Workspace>()) {}
DirectLmSolver::~DirectLmSolver() = default;

namespace {

// One solve's variables, factors and the sparse pattern of their system.
class System {
 public:
  System(GraphProblem* problem, ceres::Manifold* const* manifolds)
      : problem_(problem), manifolds_(manifolds) {}

  Status Setup(const std::vector<FactorId>& factors, const std::vector<Key>& variables,
               const LinearizedMarginal* prior);
  int dimension() const { return dimension_; }
  // Evaluates the cost at the current values; with `linearize` also the gradient and
  // the Gauss-Newton Hessian (upper triangle in `hessian_`). False when a factor cannot
  // be evaluated or is not finite.
  bool Evaluate(bool linearize, double* cost);
  Eigen::SparseMatrix<double>& hessian() { return hessian_; }
  const Eigen::VectorXd& gradient() const { return gradient_; }
  const std::vector<int>& diagonal() const { return diagonal_; }
  // x ← x ⊞ δ, keeping the old values for Restore.
  void Step(const Eigen::VectorXd& delta);
  void Restore();
  double ValueNorm() const;
  // δᵀHδ with the stored upper triangle.
  double Quadratic(const Eigen::VectorXd& delta) const;

 private:
  struct Variable {
    Key key;
    VariableType type;
    int offset;
    double* data;
    RowMatrix plus_jacobian;  // ambient x tangent at the current value
  };
  struct Factor {
    const ceres::CostFunction* cost;
    std::vector<const double*> parameters;
    std::vector<int> variables;  // free variable index per parameter block, -1 fixed
    std::vector<RowMatrix> ambient;  // Jacobians
    std::vector<int> column;         // per parameter: its columns in `tangent`, -1 fixed
    // The free blocks' Jacobians in tangent coordinates side by side, and their JᵀJ
    // (upper triangle): one product per factor rather than one per pair of blocks.
    RowMatrix tangent;
    Eigen::MatrixXd gauss_newton;
    Eigen::VectorXd tangent_gradient;
    std::vector<double*> jacobians;
    Eigen::VectorXd residual;
    // Per pair (a, b) of free parameter blocks with offset(a) <= offset(b): where row
    // offset(a) is among the entries of each column of b (the same in all of them).
    std::vector<std::pair<int, int>> pairs;
    std::vector<int> within;
  };
  // The upper triangle's pattern from `row_blocks` (per variable, the variables of
  // its column's blocks); `within` gets each block's place in its columns.
  void BuildPattern(std::vector<std::vector<int>>* row_blocks,
                    std::vector<std::vector<int>>* within);

  GraphProblem* problem_;
  ceres::Manifold* const* manifolds_;
  const LinearizedMarginal* prior_ = nullptr;
  std::vector<Variable> variables_;
  std::vector<Factor> factors_;
  int dimension_ = 0;
  int prior_start_ = 0;              // the prior's free block: [prior_start_, dimension_)
  std::vector<int> prior_variable_;  // per prior block: free variable index or -1
  Eigen::SparseMatrix<double> hessian_;
  Eigen::VectorXd gradient_;
  std::vector<int> diagonal_;        // value index of each diagonal entry
  std::vector<Eigen::VectorXd> saved_;
};

void System::BuildPattern(std::vector<std::vector<int>>* row_blocks,
                          std::vector<std::vector<int>>* within) {
  // Variable indices are in offset order, so sorted blocks are sorted rows, and the
  // diagonal block comes last in its columns.
  std::vector<int> columns(dimension_ + 1, 0);
  within->resize(variables_.size());
  for (size_t v = 0; v < variables_.size(); ++v) {
    std::vector<int>& rows = (*row_blocks)[v];
    std::sort(rows.begin(), rows.end());
    rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
    int above = 0;  // rows of the off-diagonal blocks
    for (const int u : rows) {
      (*within)[v].push_back(above);
      if (u != static_cast<int>(v)) above += TangentSize(variables_[u].type);
    }
    const int offset = variables_[v].offset;
    for (int c = 0; c < TangentSize(variables_[v].type); ++c) {
      columns[offset + c + 1] = columns[offset + c] + above + c + 1;
    }
  }
  hessian_.resize(dimension_, dimension_);
  hessian_.resizeNonZeros(columns[dimension_]);
  std::copy(columns.begin(), columns.end(), hessian_.outerIndexPtr());
  int* inner = hessian_.innerIndexPtr();
  for (size_t v = 0; v < variables_.size(); ++v) {
    const int offset = variables_[v].offset;
    for (int c = 0; c < TangentSize(variables_[v].type); ++c) {
      int at = columns[offset + c];
      for (const int u : (*row_blocks)[v]) {
        const int rows = u == static_cast<int>(v) ? c + 1 : TangentSize(variables_[u].type);
        for (int r = 0; r < rows; ++r) inner[at++] = variables_[u].offset + r;
      }
    }
  }
}

Status System::Setup(const std::vector<FactorId>& factors, const std::vector<Key>& variables,
                     const LinearizedMarginal* prior) {
  prior_ = (prior != nullptr && !prior->empty()) ? prior : nullptr;
  std::unordered_map<Key, int> index;
  auto add = [&](Key key) {
    if (problem_->IsConstant(key) || index.count(key) > 0) return;
    const VariableType type = problem_->Type(key);
    index[key] = static_cast<int>(variables_.size());
    variables_.push_back(Variable{key, type, dimension_, problem_->MutableData(key), {}});
    dimension_ += TangentSize(type);
  };
  // The prior's variables last, in its block order: its dense block is then one
  // contiguous trailing block of the system.
  std::unordered_set<Key> in_prior;
  if (prior_ != nullptr) in_prior.insert(prior_->keys.begin(), prior_->keys.end());
  for (const Key key : variables) {
    CHECK(problem_->HasVariable(key)) << "unknown variable " << key;
    if (in_prior.count(key) == 0) add(key);
  }
  prior_start_ = dimension_;
  if (prior_ != nullptr) {
    for (const Key key : prior_->keys) {
      CHECK(problem_->HasVariable(key)) << "prior on unknown variable " << key;
      add(key);
      const auto it = index.find(key);
      prior_variable_.push_back(it == index.end() ? -1 : it->second);
    }
  }
  // Per variable: the variables of the blocks in its columns (itself, its factors'
  // earlier variables, the earlier ones of the prior's dense block).
  std::vector<std::vector<int>> row_blocks(variables_.size());
  const int first_prior = static_cast<int>(variables_.size()) -
                          static_cast<int>(std::count_if(variables_.begin(), variables_.end(),
                                                         [&](const Variable& v) {
                                                           return v.offset >= prior_start_;
                                                         }));
  for (int v = 0; v < static_cast<int>(variables_.size()); ++v) {
    if (v >= first_prior) {
      for (int u = first_prior; u < v; ++u) row_blocks[v].push_back(u);
    }
    row_blocks[v].push_back(v);
  }
  factors_.resize(factors.size());
  for (size_t f = 0; f < factors.size(); ++f) {
    Factor& factor = factors_[f];
    factor.cost = problem_->CostFunction(factors[f]);
    const std::vector<Key>& keys = problem_->FactorKeys(factors[f]);
    const int m = factor.cost->num_residuals();
    factor.residual.resize(m);
    for (const Key key : keys) {
      factor.parameters.push_back(problem_->Value(key).data());
      const auto it = index.find(key);
      if (it == index.end() && !problem_->IsConstant(key)) {
        return Status::Error("direct LM: factor " + std::to_string(factors[f]) +
                             " touches variable " + std::to_string(key) +
                             " outside the solve");
      }
      factor.variables.push_back(it == index.end() ? -1 : it->second);
      factor.ambient.emplace_back(m, AmbientSize(problem_->Type(key)));
    }
    for (RowMatrix& jacobian : factor.ambient) factor.jacobians.push_back(jacobian.data());
    int columns = 0;
    for (const int v : factor.variables) {
      factor.column.push_back(v < 0 ? -1 : columns);
      if (v >= 0) columns += TangentSize(variables_[v].type);
    }
    factor.tangent.resize(m, columns);
    factor.gauss_newton.resize(columns, columns);
    factor.tangent_gradient.resize(columns);
    for (size_t a = 0; a < keys.size(); ++a) {
      for (size_t b = 0; b < keys.size(); ++b) {
        const int va = factor.variables[a], vb = factor.variables[b];
        if (va < 0 || vb < 0) continue;
        const int ra = variables_[va].offset, cb = variables_[vb].offset;
        if (ra > cb || (ra == cb && a > b)) continue;  // upper triangle, each pair once
        factor.pairs.emplace_back(static_cast<int>(a), static_cast<int>(b));
        row_blocks[vb].push_back(va);
      }
    }
  }
  std::vector<std::vector<int>> within;
  BuildPattern(&row_blocks, &within);
  diagonal_.resize(dimension_);
  for (int c = 0; c < dimension_; ++c) diagonal_[c] = hessian_.outerIndexPtr()[c + 1] - 1;
  for (Factor& factor : factors_) {
    for (const auto& [a, b] : factor.pairs) {
      const int va = factor.variables[a], vb = factor.variables[b];
      const std::vector<int>& rows = row_blocks[vb];
      const auto at = std::lower_bound(rows.begin(), rows.end(), va);
      factor.within.push_back(within[vb][at - rows.begin()]);
    }
  }
  gradient_.resize(dimension_);
  saved_.resize(variables_.size());
  return Status::Ok();
}

bool System::Evaluate(bool linearize, double* cost) {
  *cost = 0.0;
  if (linearize) {
    std::fill(hessian_.valuePtr(), hessian_.valuePtr() + hessian_.nonZeros(), 0.0);
    gradient_.setZero();
    for (Variable& variable : variables_) {
      const ceres::Manifold& manifold = *manifolds_[static_cast<int>(variable.type)];
      variable.plus_jacobian.resize(manifold.AmbientSize(), manifold.TangentSize());
      manifold.PlusJacobian(variable.data, variable.plus_jacobian.data());
    }
  }
  double* values = hessian_.valuePtr();
  for (Factor& factor : factors_) {
    if (!factor.cost->Evaluate(factor.parameters.data(), factor.residual.data(),
                               linearize ? factor.jacobians.data() : nullptr) ||
        !factor.residual.allFinite()) {
      return false;
    }
    *cost += 0.5 * factor.residual.squaredNorm();
    if (!linearize) continue;
    RowMatrix& tangent = factor.tangent;
    for (size_t k = 0; k < factor.parameters.size(); ++k) {
      if (factor.variables[k] < 0) continue;
      const Variable& variable = variables_[factor.variables[k]];
      tangent.middleCols(factor.column[k], variable.plus_jacobian.cols()).noalias() =
          factor.ambient[k] * variable.plus_jacobian;
    }
    factor.tangent_gradient.noalias() = tangent.transpose() * factor.residual;
    Eigen::MatrixXd& gauss_newton = factor.gauss_newton;
    if (tangent.cols() > kRankUpdateColumns) {
      gauss_newton.setZero();
      gauss_newton.selfadjointView<Eigen::Upper>().rankUpdate(tangent.transpose());
    } else {
      gauss_newton.noalias() = tangent.transpose() * tangent;
    }
    for (size_t k = 0; k < factor.parameters.size(); ++k) {
      if (factor.variables[k] < 0) continue;
      const Variable& variable = variables_[factor.variables[k]];
      const int size = static_cast<int>(variable.plus_jacobian.cols());
      gradient_.segment(variable.offset, size) +=
          factor.tangent_gradient.segment(factor.column[k], size);
    }
    for (size_t p = 0; p < factor.pairs.size(); ++p) {
      const auto [a, b] = factor.pairs[p];
      const int ca = factor.column[a], cb = factor.column[b];
      const int na = TangentSize(variables_[factor.variables[a]].type);
      const int nb = TangentSize(variables_[factor.variables[b]].type);
      // The upper triangle of JᵀJ holds the pair in the factor's block order.
      const SmallMatrix block = ca <= cb
                                    ? SmallMatrix(gauss_newton.block(ca, cb, na, nb))
                                    : SmallMatrix(gauss_newton.block(cb, ca, nb, na).transpose());
      const bool diagonal = factor.variables[a] == factor.variables[b];
      const int* start = hessian_.outerIndexPtr() + variables_[factor.variables[b]].offset;
      for (int c = 0; c < block.cols(); ++c) {
        const int rows = diagonal ? c + 1 : static_cast<int>(block.rows());
        double* column = values + start[c] + factor.within[p];
        for (int r = 0; r < rows; ++r) column[r] += block(r, c);
      }
    }
  }
  if (prior_ == nullptr) return std::isfinite(*cost);
  // ½δᵀΛδ + gᵀδ with δ = x ⊟ x̄ per block; gradient Jᵀ(Λδ + g), Hessian JᵀΛJ with J
  // the tangent Jacobian of the Minus map at x (block diagonal).
  const int n = prior_->TangentDimension();
  Eigen::VectorXd delta(n);
  std::vector<SmallRowMatrix> minus_jacobian(prior_->keys.size());
  std::vector<int> tangent_offset(prior_->keys.size());
  for (size_t i = 0, a = 0, t = 0; i < prior_->keys.size(); ++i) {
    const VariableType type = prior_->types[i];
    const double* value = problem_->Value(prior_->keys[i]).data();
    SmallRowMatrix ambient(TangentSize(type), AmbientSize(type));
    MinusWithJacobian(type, value, prior_->linearization_point.data() + a, delta.data() + t,
                      linearize ? ambient.data() : nullptr);
    if (linearize && prior_variable_[i] >= 0) {
      minus_jacobian[i] = ambient * variables_[prior_variable_[i]].plus_jacobian;
    }
    tangent_offset[i] = static_cast<int>(t);
    a += AmbientSize(type);
    t += TangentSize(type);
  }
  const Eigen::VectorXd pull = prior_->information * delta + prior_->gradient;  // Λδ + g
  *cost += 0.5 * delta.dot(pull - prior_->gradient) + prior_->gradient.dot(delta);
  if (!linearize) return std::isfinite(*cost);
  for (size_t j = 0; j < prior_->keys.size(); ++j) {
    if (prior_variable_[j] < 0) continue;
    const Variable& vj = variables_[prior_variable_[j]];
    const int nj = TangentSize(vj.type);
    gradient_.segment(vj.offset, nj).noalias() +=
        minus_jacobian[j].transpose() * pull.segment(tangent_offset[j], nj);
    for (size_t i = 0; i <= j; ++i) {
      if (prior_variable_[i] < 0) continue;
      const Variable& vi = variables_[prior_variable_[i]];
      const int ni = TangentSize(vi.type);
      const SmallMatrix block =
          minus_jacobian[i].transpose() *
          prior_->information.block(tangent_offset[i], tangent_offset[j], ni, nj) *
          minus_jacobian[j];
      for (int c = 0; c < nj; ++c) {
        // Column vj.offset + c of the trailing dense block: its rows prior_start_ ..
        // the diagonal are the column's last entries.
        const int col = vj.offset + c;
        const int first = hessian_.outerIndexPtr()[col + 1] - (col - prior_start_ + 1);
        const int rows = i == j ? c + 1 : ni;
        for (int r = 0; r < rows; ++r) values[first + vi.offset - prior_start_ + r] += block(r, c);
      }
    }
  }
  return std::isfinite(*cost);
}

void System::Step(const Eigen::VectorXd& delta) {
  for (size_t v = 0; v < variables_.size(); ++v) {
    Variable& variable = variables_[v];
    const int ambient = AmbientSize(variable.type);
    saved_[v] = Eigen::Map<const Eigen::VectorXd>(variable.data, ambient);
    ManifoldPlus(variable.type, saved_[v].data(), delta.data() + variable.offset,
                 variable.data);
  }
}

void System::Restore() {
  for (size_t v = 0; v < variables_.size(); ++v) {
    Eigen::Map<Eigen::VectorXd>(variables_[v].data, saved_[v].size()) = saved_[v];
  }
}

double System::ValueNorm() const {
  double squared = 0.0;
  for (const Variable& variable : variables_) {
    squared +=
        Eigen::Map<const Eigen::VectorXd>(variable.data, AmbientSize(variable.type))
            .squaredNorm();
  }
  return std::sqrt(squared);
}

double System::Quadratic(const Eigen::VectorXd& delta) const {
  double sum = 0.0;
  for (int c = 0; c < hessian_.outerSize(); ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(hessian_, c); it; ++it) {
      const double term = it.value() * delta[it.row()] * delta[c];
      sum += it.row() == c ? term : 2.0 * term;
    }
  }
  return sum;
}

}  // namespace

Status DirectLmSolver::Solve(GraphProblem* problem, const std::vector<FactorId>& factors,
                             const std::vector<Key>& variables,
                             const LinearizedMarginal* prior, const DirectLmOptions& options,
                             DirectLmSummary* summary) {
  *summary = DirectLmSummary();
  ceres::Manifold* manifolds[3] = {workspace_->manifolds[0].get(),
                                   workspace_->manifolds[1].get(),
                                   workspace_->manifolds[2].get()};
  System system(problem, manifolds);
  Status status = system.Setup(factors, variables, prior);

  if (!status.ok()) return status;
  const int n = system.dimension();
  double cost = 0.0;
  if (!system.Evaluate(true, &cost)) {
    return Status::Error("direct LM: a factor cannot be evaluated at the start");
  }
  summary->initial_cost = summary->final_cost = cost;
  if (n == 0) {
    summary->converged = true;
    return Status::Ok();
  }
  cholmod_common& common = workspace_->common;
  Eigen::SparseMatrix<double>& hessian = system.hessian();
  std::vector<double> damped(hessian.nonZeros());
  cholmod_sparse view = CholmodViewOfUpper(hessian);
  view.x = damped.data();
  cholmod_factor* factor = cholmod_analyze(&view, &common);
  CHECK(factor != nullptr) << "CHOLMOD analysis failed";
  double radius = options.initial_trust_region_radius;
  double decrease_factor = 2.0;
  Eigen::MatrixXd rhs(n, 1);
  Eigen::VectorXd delta(n);
  bool refactor = true;  // the next iteration factors the current point's system
  bool stale = false;    // the factor is of an earlier point's system
  while (summary->iterations < options.max_iterations) {
    ++summary->iterations;
    bool solved = true;
    if (refactor) {
      std::copy(hessian.valuePtr(), hessian.valuePtr() + hessian.nonZeros(), damped.begin());
      for (int c = 0; c < n; ++c) {
        const int at = system.diagonal()[c];
        damped[at] += std::clamp(hessian.valuePtr()[at], kMinDiagonal, kMaxDiagonal) / radius;
      }
      cholmod_factorize(&view, factor, &common);
      solved = common.status == CHOLMOD_OK && static_cast<int>(factor->minor) == n;
      ++summary->factorizations;
      refactor = false;
      stale = false;
    }
    if (solved) {
      rhs = -system.gradient();
      cholmod_dense b = CholmodViewOf(rhs);
      cholmod_dense* x = cholmod_solve(CHOLMOD_A, factor, &b, &common);
      CHECK(x != nullptr) << "CHOLMOD solve failed";
      delta = Eigen::Map<const Eigen::VectorXd>(static_cast<const double*>(x->x), n);
      cholmod_free_dense(&x, &common);
      solved = delta.allFinite();
    }
    double model_decrease = 0.0;
    if (solved) {
      // The current point's quadratic model, whichever system gave the step.
      model_decrease = -(system.gradient().dot(delta) + 0.5 * system.Quadratic(delta));
      const double x_norm = system.ValueNorm();
      if (delta.norm() <= options.parameter_tolerance * (x_norm + options.parameter_tolerance)) {
        summary->converged = true;
        break;
      }
    }
    double new_cost = 0.0;
    bool accepted = false;
    if (solved && model_decrease > 0.0) {
      system.Step(delta);
      if (system.Evaluate(false, &new_cost)) {
        const double rho = (cost - new_cost) / model_decrease;
        accepted = rho > kMinRelativeDecrease;
        if (accepted) {
          radius = std::min(
              kMaxRadius, radius / std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3)));
          decrease_factor = 2.0;
        }
      }
      if (!accepted) system.Restore();
    }
    if (!accepted) {
      // A step from an earlier point's factor: retry with this point's before damping
      // more.
      if (!stale || !solved) {
        radius /= decrease_factor;
        decrease_factor *= 2.0;
      }
      refactor = true;
      continue;
    }
    ++summary->successful_iterations;
    const double change = cost - new_cost;
    cost = new_cost;
    if (std::abs(change) <= options.function_tolerance * std::abs(cost)) {
      summary->converged = true;
      break;
    }
    // Jacobians at the accepted point (its residuals evaluated already).
    if (summary->iterations < options.max_iterations && !system.Evaluate(true, &cost)) break;
    stale = true;
    refactor = delta.lpNorm<Eigen::Infinity>() > options.reuse_factorization_below;
  }
  cholmod_free_factor(&factor, &common);
  summary->final_cost = cost;
  return Status::Ok();
}

}  // namespace csslam
