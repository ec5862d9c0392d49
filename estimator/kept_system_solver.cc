#include "estimator/kept_system_solver.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include <ceres/cost_function.h>
#include <ceres/manifold.h>
#include <Eigen/SparseCore>
#include <glog/logging.h>

#include "estimator/linear/schur_complement.h"
#include "estimator/linear/sparse_cholesky.h"
#include "estimator/marginalization.h"
#include "factors/pose_manifolds.h"

namespace csslam {

bool KeptSystemSolverOptions::IsValid(std::string* error) const {
  if (max_iterations < 0) {
    *error = "max_iterations must be >= 0";
    return false;
  }
  if (!(function_tolerance >= 0.0) || !(gradient_tolerance >= 0.0) ||
      !(parameter_tolerance >= 0.0)) {
    *error = "tolerances must be >= 0";
    return false;
  }
  if (!(initial_trust_region_radius > 0.0) || !std::isfinite(initial_trust_region_radius)) {
    *error = "initial_trust_region_radius must be finite and > 0";
    return false;
  }
  return true;
}

namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point since) {
  return std::chrono::duration<double>(Clock::now() - since).count();
}

// Ceres' Levenberg-Marquardt constants (trust_region_strategy.h, solver.h).
constexpr double kMinRelativeDecrease = 1e-3;
constexpr double kMaxRadius = 1e16;
constexpr double kMinRadius = 1e-32;
constexpr double kMinDiagonal = 1e-6;
constexpr double kMaxDiagonal = 1e32;
// A step that lowered the cost by at most this fraction ends Gauss-Newton's fast phase:
// the next step is tinier still (the square of this one, near an optimum), and H has
// barely moved, so it is computed with the factor just used (exact gradient, so the
// optimum is unchanged) rather than a new factorization, the one that mostly only
// confirmed convergence (about one of the server's 3.8 per cycle). At most one such step
// in a row; it is judged and accepted like any other.
constexpr double kReuseBelow = 1e-6;

}  // namespace

// The kept system: the free variables (in the order first seen), one block of columns
// each (placed in AMD order), H's upper triangle in compressed columns, and per factor
// where its Jᵀ J entries go.
struct KeptSystemSolver::Layout {
  struct Variable {
    Key key;
    VariableType type;
    double* data;
    int offset;   // tangent offset
    int tangent;  // tangent size
  };
  // A factor's keys and slots live in the shared arrays below, not in vectors of its
  // own: a linearization visits every factor, and each separate allocation it touched
  // was a cache miss.
  struct Factor {
    FactorId id;
    const ceres::CostFunction* cost;
    int residuals;   // cost->num_residuals()
    int keys;        // parameter blocks
    int first_key;   // in key_parameters, key_blocks, key_sizes
    int first_slot;  // in slots
    int num_slots;
  };
  std::vector<const double*> key_parameters;  // each key's values
  std::vector<int> key_blocks;  // each key's variable index, -1 for a constant one
  std::vector<int> key_sizes;   // each key's ambient size
  std::vector<int> slots;       // positions in H's values, in Add's visiting order

  std::vector<Variable> variables;
  std::unordered_map<Key, int> index;
  std::vector<Factor> factors;
  std::unordered_map<FactorId, int> factor_index;
  std::vector<Key> constants;  // the variables constant at the last Build
  // The problem the last Build laid out, and its reshapes() then: while they hold,
  // the problem has only grown since (GraphProblem::reshapes).
  std::uint64_t problem_instance = 0;
  std::uint64_t problem_reshapes = 0;
  bool OnlyGrown(const GraphProblem& problem) const {
    return problem.instance() == problem_instance && problem.reshapes() == problem_reshapes;
  }
  int dimension = 0;
  Eigen::SparseMatrix<double> upper;     // H's pattern; values: H at the last linearization
  std::vector<int> diagonal;             // position of each H(c, c) in the values
  std::vector<int> block_starts, block_pattern;  // the blocks' upper pattern, by index
  std::vector<int> position;  // each block's place in the columns (its AMD order)
  // The columns come in AMD order: the factor keeps them (not postordered: that would
  // permute, and a permuted factorization copies H twice).
  SparseCholesky cholesky{[] {
    SparseCholeskyOptions o;
    o.ordering = SparseCholeskyOptions::Ordering::kNatural;
    o.postorder = false;
    return o;
  }()};
  std::unique_ptr<ceres::Manifold> manifolds[3] = {MakeManifold(VariableType::kPose2),
                                                   MakeManifold(VariableType::kPose3),
                                                   MakeManifold(VariableType::kPoint3)};

  // Whether `problem` has exactly the variables (with their constness) and factors
  // laid out, plus possibly new ones appended; false means a rebuild from scratch.
  bool Current(const GraphProblem& problem) const;
  void Build(GraphProblem& problem);
  // Whether `problem` is the one the last Solve returned, at its values (Marginal's
  // precondition).
  Status CheckSolved(const GraphProblem& problem) const;
  // Adds `sign` times factor f's Jᵀr and upper JᵀJ (with `linearize`) to `gradient` and
  // `h`, and ‖r‖² to *squared_norm, at the current values; false if it cannot be
  // evaluated.
  bool Add(const Factor& f, bool linearize, double sign, double* h, Eigen::VectorXd* gradient,
           double* squared_norm);
  // The kept H's values (`upper`'s pattern) and b with the factors `excluded`
  // subtracted, at the current values (Marginal's: the history's part).
  Status Without(const std::vector<FactorId>& excluded, std::vector<double>* h,
                 Eigen::VectorXd* b);
  // The upper triangle of the symmetric matrix with `upper`'s pattern and values `h`
  // restricted to the columns `columns` (layout columns, each once), in that order:
  // place p of *restricted is layout column columns[p]; sorted compressed columns.
  void Restricted(const std::vector<int>& columns, const std::vector<double>& h,
                  Eigen::SparseMatrix<double>* restricted) const;
  // The free variables' values (ambient, layout order).
  void Snapshot(std::vector<double>* values) const {
    values->clear();
    for (const Variable& v : variables) {
      values->insert(values->end(), v.data, v.data + AmbientSize(v.type));
    }
  }

  Eigen::VectorXd gradient;        // at the last linearization
  std::vector<double> solved_at;   // the values the last Solve returned (Snapshot)
  bool linearized_at_solution = false;
  // Add's scratch.
  std::vector<double> residual, ambient, tangent, plus_jacobian;
  std::vector<double*> jacobian_pointers;
  std::vector<int> tangent_start;
};

bool KeptSystemSolver::Layout::Current(const GraphProblem& problem) const {
  if (problem.NumFactors() != static_cast<int>(factors.size())) return false;
  if (OnlyGrown(problem)) {
    return problem.NumVariables() == static_cast<int>(variables.size() + constants.size());
  }
  int free = 0;
  for (const Key key : problem.Keys()) {
    if (problem.IsConstant(key)) continue;
    ++free;
    if (index.count(key) == 0) return false;
  }
  if (free != static_cast<int>(variables.size())) return false;
  // The same storage (a variable removed and added again under its key has new values).
  for (const Variable& v : variables) {
    if (problem.Value(v.key).data() != v.data) return false;
  }
  for (const FactorId id : problem.FactorIds()) {
    if (factor_index.count(id) == 0) return false;
  }
  return true;
}

void KeptSystemSolver::Layout::Build(GraphProblem& problem) {
  // A grown problem (every variable laid out still free, every factor still there)
  // keeps its columns and factors, new ones appended; anything else starts afresh.
  // Variables keep their storage (GraphProblem's values do not move), so only new
  // ones are looked up.
  const bool only_grown = OnlyGrown(problem);
  if (!only_grown) {
    bool grown = true;
    for (const Variable& v : variables) {
      grown = grown && problem.HasVariable(v.key) && !problem.IsConstant(v.key) &&
              problem.Value(v.key).data() == v.data;
    }
    for (const Factor& f : factors) grown = grown && problem.HasFactor(f.id);
    // A variable freed since (a shared map's gauge, when its part is tied to another's)
    // has no column in the factors laid out: they must be laid out again.
    for (const Key key : constants) {
      grown = grown && problem.HasVariable(key) && problem.IsConstant(key);
    }
    constants.clear();
    if (!grown) {
      variables.clear();
      index.clear();
      factors.clear();
      factor_index.clear();
      key_parameters.clear();
      key_blocks.clear();
      key_sizes.clear();
    }
  }
  const std::unordered_set<Key> known_constants(constants.begin(), constants.end());
  for (const Key key : problem.Keys()) {
    if (index.count(key) > 0 || known_constants.count(key) > 0) continue;
    const GraphProblem::VariableView view = problem.ViewVariable(key);
    if (view.constant) {
      constants.push_back(key);
      continue;
    }
    index[key] = static_cast<int>(variables.size());
    variables.push_back({key, view.type, view.data, 0, TangentSize(view.type)});
  }
  problem_instance = problem.instance();
  problem_reshapes = problem.reshapes();
  for (const FactorId id : problem.FactorIds()) {
    if (factor_index.count(id) > 0) continue;
    const GraphProblem::FactorView view = problem.ViewFactor(id);
    Factor f;
    f.id = id;
    f.cost = view.cost;
    f.residuals = view.cost->num_residuals();
    f.keys = static_cast<int>(view.keys->size());
    f.first_key = static_cast<int>(key_blocks.size());
    f.first_slot = f.num_slots = 0;
    for (int a = 0; a < f.keys; ++a) {
      const Key key = (*view.keys)[a];
      key_parameters.push_back(problem.Value(key).data());
      const auto it = index.find(key);
      key_blocks.push_back(it == index.end() ? -1 : it->second);
      key_sizes.push_back(view.cost->parameter_block_sizes()[a]);
    }
    factor_index[id] = static_cast<int>(factors.size());
    factors.push_back(f);
  }
  // The block pattern (by variable index: each block j with the blocks i <= j it meets,
  // sorted), and its AMD ordering (as Ceres orders): the columns are laid out in that
  // order, so that H is kept already permuted (CHOLMOD then factors it as it is, with
  // no permuted copies: they were 6% of a cycle).
  const int nb = static_cast<int>(variables.size());
  std::vector<std::vector<int>> block_rows(nb);
  for (int j = 0; j < nb; ++j) block_rows[j].push_back(j);
  for (const Factor& f : factors) {
    const int* blocks = key_blocks.data() + f.first_key;
    for (int x = 0; x < f.keys; ++x) {
      for (int y = 0; y < f.keys; ++y) {
        const int a = blocks[x];
        const int b = blocks[y];
        if (a >= 0 && b >= 0 && a < b) block_rows[b].push_back(a);
      }
    }
  }
  block_starts.assign(nb + 1, 0);
  block_pattern.clear();
  for (int j = 0; j < nb; ++j) {
    std::vector<int>& rows = block_rows[j];
    std::sort(rows.begin(), rows.end());
    rows.erase(std::unique(rows.begin(), rows.end()), rows.end());
    block_pattern.insert(block_pattern.end(), rows.begin(), rows.end());
    block_starts[j + 1] = static_cast<int>(block_pattern.size());
  }
  std::vector<int> block_order(nb);
  CHECK(nb == 0 || cholesky.AmdOrdering(nb, block_starts.data(), block_pattern.data(),
                                        block_order.data()))
      << "kept system: AMD ordering failed";
  position.assign(nb, 0);
  dimension = 0;
  for (int at = 0; at < nb; ++at) {
    position[block_order[at]] = at;
    Variable& v = variables[block_order[at]];
    v.offset = dimension;
    dimension += v.tangent;
  }
  // The same pattern by position: for each place j the places i <= j it meets, and
  // where each one's rows start inside the column.
  std::vector<std::vector<int>> placed_rows(nb);
  for (int b = 0; b < nb; ++b) {
    for (const int a : block_rows[b]) {
      const int pa = position[a];
      const int pb = position[b];
      placed_rows[std::max(pa, pb)].push_back(std::min(pa, pb));
    }
  }
  std::vector<std::vector<int>> relative(nb);  // parallel to placed_rows
  for (int j = 0; j < nb; ++j) {
    std::vector<int>& rows = placed_rows[j];
    std::sort(rows.begin(), rows.end());
    int at = 0;
    for (const int i : rows) {
      relative[j].push_back(at);
      at += variables[block_order[i]].tangent;
    }
  }
  const auto relative_offset = [&](int i, int j) {
    const std::vector<int>& rows = placed_rows[j];
    return relative[j][std::lower_bound(rows.begin(), rows.end(), i) - rows.begin()];
  };
  // Scalar compressed columns: column q of the block at place j holds every row of the
  // blocks placed before it in its list, then the diagonal block's rows up to q.
  std::vector<int> starts(dimension + 1, 0);
  std::vector<int> rows;
  for (int j = 0; j < nb; ++j) {
    const Variable& vj = variables[block_order[j]];
    for (int q = 0; q < vj.tangent; ++q) {
      const int c = vj.offset + q;
      for (const int i : placed_rows[j]) {
        const Variable& vi = variables[block_order[i]];
        const int count = i == j ? q + 1 : vi.tangent;
        for (int r = 0; r < count; ++r) rows.push_back(vi.offset + r);
      }
      starts[c + 1] = static_cast<int>(rows.size());
    }
  }
  upper = Eigen::SparseMatrix<double>(dimension, dimension);
  upper.resizeNonZeros(static_cast<Eigen::Index>(rows.size()));
  std::copy(starts.begin(), starts.end(), upper.outerIndexPtr());
  std::copy(rows.begin(), rows.end(), upper.innerIndexPtr());
  std::fill(upper.valuePtr(), upper.valuePtr() + rows.size(), 0.0);
  diagonal.resize(dimension);
  for (int c = 0; c < dimension; ++c) diagonal[c] = starts[c + 1] - 1;
  // Slots, visited as Add does: for each pair (a, b) of the factor's free keys with
  // block a placed before block b, or a == b, columns of b, then rows of a (rows <= the
  // column on the diagonal block).
  slots.clear();
  for (Factor& f : factors) {
    f.first_slot = static_cast<int>(slots.size());
    const int k = f.keys;
    const int* blocks = key_blocks.data() + f.first_key;
    for (int a = 0; a < k; ++a) {
      for (int b = 0; b < k; ++b) {
        const int ia = blocks[a];
        const int ib = blocks[b];
        if (ia < 0 || ib < 0 || !(position[ia] < position[ib] || a == b)) continue;
        const int rel = relative_offset(position[ia], position[ib]);
        for (int q = 0; q < variables[ib].tangent; ++q) {
          const int c = variables[ib].offset + q;
          const int count = a == b ? q + 1 : variables[ia].tangent;
          for (int r = 0; r < count; ++r) slots.push_back(starts[c] + rel + r);
        }
      }
    }
    f.num_slots = static_cast<int>(slots.size()) - f.first_slot;
  }
}

Status KeptSystemSolver::Layout::CheckSolved(const GraphProblem& problem) const {
  if (!linearized_at_solution || !Current(problem)) {
    return Status::Error("kept system: the problem has changed since the last Solve");
  }
  std::vector<double> values;
  Snapshot(&values);
  if (values != solved_at) {
    return Status::Error("kept system: the values have changed since the last Solve");
  }
  return Status::Ok();
}

Status KeptSystemSolver::Layout::Without(const std::vector<FactorId>& excluded,
                                         std::vector<double>* h, Eigen::VectorXd* b) {
  h->assign(upper.valuePtr(), upper.valuePtr() + upper.nonZeros());
  *b = gradient;
  double squared_norm = 0.0;
  for (const FactorId id : excluded) {
    const auto it = factor_index.find(id);
    if (it == factor_index.end()) {
      return Status::Error("kept system: unknown factor " + std::to_string(id));
    }
    if (!Add(factors[it->second], true, -1.0, h->data(), b, &squared_norm)) {
      return Status::Error("kept system: factor " + std::to_string(id) +
                           " cannot be evaluated at the current values");
    }
  }
  return Status::Ok();
}

void KeptSystemSolver::Layout::Restricted(const std::vector<int>& columns,
                                          const std::vector<double>& h,
                                          Eigen::SparseMatrix<double>* restricted) const {
  const int m = static_cast<int>(columns.size());
  std::vector<int> place(dimension, -1);
  for (int p = 0; p < m; ++p) {
    CHECK_EQ(place[columns[p]], -1) << "column " << columns[p] << " listed twice";
    place[columns[p]] = p;
  }
  const int* outer = upper.outerIndexPtr();
  const int* inner = upper.innerIndexPtr();
  // Entry (r, c), r <= c, goes to column max(place[r], place[c]) of the result.
  std::vector<int> starts(m + 1, 0);
  for (const int c : columns) {
    for (int e = outer[c]; e < outer[c + 1]; ++e) {
      if (place[inner[e]] >= 0) ++starts[std::max(place[inner[e]], place[c]) + 1];
    }
  }
  for (int p = 0; p < m; ++p) starts[p + 1] += starts[p];
  *restricted = Eigen::SparseMatrix<double>(m, m);
  restricted->resizeNonZeros(starts[m]);
  std::copy(starts.begin(), starts.end(), restricted->outerIndexPtr());
  std::vector<int> next(starts.begin(), starts.end() - 1);
  int* rows = restricted->innerIndexPtr();
  double* values = restricted->valuePtr();
  for (const int c : columns) {
    for (int e = outer[c]; e < outer[c + 1]; ++e) {
      const int r = place[inner[e]];
      if (r < 0) continue;
      const int at = next[std::max(r, place[c])]++;
      rows[at] = std::min(r, place[c]);
      values[at] = h[e];
    }
  }
  std::vector<std::pair<int, double>> column;  // rows ascending within each column
  for (int p = 0; p < m; ++p) {
    column.clear();
    for (int e = starts[p]; e < starts[p + 1]; ++e) column.emplace_back(rows[e], values[e]);
    std::sort(column.begin(), column.end());
    for (int e = starts[p]; e < starts[p + 1]; ++e) {
      rows[e] = column[e - starts[p]].first;
      values[e] = column[e - starts[p]].second;
    }
  }
}

bool KeptSystemSolver::Layout::Add(const Factor& f, bool linearize, double sign, double* h,
                                   Eigen::VectorXd* gradient, double* squared_norm) {
  const int m = f.residuals;
  const int k = f.keys;
  const int* blocks = key_blocks.data() + f.first_key;
  const double* const* parameters = key_parameters.data() + f.first_key;
  const int* sizes = key_sizes.data() + f.first_key;
  const int* factor_slots = slots.data() + f.first_slot;
  residual.resize(m);
  if (!linearize) {
    if (!f.cost->Evaluate(parameters, residual.data(), nullptr)) return false;
  } else {
    int ambient_total = 0;
    for (int a = 0; a < k; ++a) ambient_total += sizes[a];
    ambient.resize(static_cast<size_t>(m) * ambient_total);
    jacobian_pointers.resize(k);
    int at = 0;
    for (int a = 0; a < k; ++a) {
      jacobian_pointers[a] = blocks[a] < 0 ? nullptr : ambient.data() + at;
      at += m * sizes[a];
    }
    if (!f.cost->Evaluate(parameters, residual.data(), jacobian_pointers.data())) {
      return false;
    }
    // Tangent Jacobians: the ambient one times the Plus Jacobian (identity for SE(2) and
    // points).
    tangent_start.assign(k + 1, 0);
    for (int a = 0; a < k; ++a) {
      tangent_start[a + 1] =
          tangent_start[a] + (blocks[a] < 0 ? 0 : variables[blocks[a]].tangent);
    }
    tangent.assign(static_cast<size_t>(m) * tangent_start[k], 0.0);
    at = 0;
    for (int a = 0; a < k; ++a) {
      const int amb = sizes[a];
      if (blocks[a] >= 0) {
        const Variable& v = variables[blocks[a]];
        double* t = tangent.data() + static_cast<size_t>(m) * tangent_start[a];
        const double* j = ambient.data() + at;
        if (PlusJacobianIsIdentity(v.type)) {
          std::copy(j, j + m * amb, t);
        } else {
          plus_jacobian.resize(static_cast<size_t>(amb) * v.tangent);
          manifolds[static_cast<int>(v.type)]->PlusJacobian(v.data, plus_jacobian.data());
          for (int r = 0; r < m; ++r) {
            for (int c = 0; c < v.tangent; ++c) {
              double sum = 0.0;
              for (int e = 0; e < amb; ++e) sum += j[r * amb + e] * plus_jacobian[e * v.tangent + c];
              t[r * v.tangent + c] = sum;
            }
          }
        }
      }
      at += m * amb;
    }
    // Jᵀr and the upper JᵀJ entries, in the slots' order.
    for (int a = 0; a < k; ++a) {
      const int ia = blocks[a];
      if (ia < 0) continue;
      const Variable& va = variables[ia];
      const double* ja = tangent.data() + static_cast<size_t>(m) * tangent_start[a];
      for (int r = 0; r < va.tangent; ++r) {
        double sum = 0.0;
        for (int e = 0; e < m; ++e) sum += ja[e * va.tangent + r] * residual[e];
        (*gradient)[va.offset + r] += sign * sum;
      }
    }
    int slot = 0;
    for (int a = 0; a < k; ++a) {
      for (int b = 0; b < k; ++b) {
        const int ia = blocks[a];
        const int ib = blocks[b];
        if (ia < 0 || ib < 0 || !(position[ia] < position[ib] || a == b)) continue;
        const int ta = variables[ia].tangent;
        const int tb = variables[ib].tangent;
        const double* ja = tangent.data() + static_cast<size_t>(m) * tangent_start[a];
        const double* jb = tangent.data() + static_cast<size_t>(m) * tangent_start[b];
        for (int q = 0; q < tb; ++q) {
          const int count = a == b ? q + 1 : ta;
          for (int r = 0; r < count; ++r) {
            double sum = 0.0;
            for (int e = 0; e < m; ++e) sum += ja[e * ta + r] * jb[e * tb + q];
            h[factor_slots[slot++]] += sign * sum;
          }
        }
      }
    }
  }
  for (int e = 0; e < m; ++e) *squared_norm += residual[e] * residual[e];
  return true;
}

KeptSystemSolver::KeptSystemSolver(const KeptSystemSolverOptions& options)
    : options_(options), layout_(std::make_unique<Layout>()) {
  std::string error;
  CHECK(options_.IsValid(&error)) << error;
}

KeptSystemSolver::~KeptSystemSolver() = default;

std::int64_t KeptSystemSolver::Bytes() const {
  const Layout& l = *layout_;
  // The slots and the factors' keys, counted in ints (a pointer is two).
  const std::int64_t slots = static_cast<std::int64_t>(
      l.slots.size() + l.key_blocks.size() + l.key_sizes.size() + 2 * l.key_parameters.size());
  const std::int64_t nnz = l.upper.nonZeros();
  return nnz * static_cast<std::int64_t>(sizeof(double) + sizeof(int)) +
         (slots + 3 * static_cast<std::int64_t>(l.dimension)) *
             static_cast<std::int64_t>(sizeof(int)) +
         l.cholesky.Bytes();
}

KeptSystemSolverSummary KeptSystemSolver::Solve(GraphProblem* problem) {
  const auto start = Clock::now();
  KeptSystemSolverSummary summary;
  Layout& l = *layout_;
  const int analyses_before = l.cholesky.analyses();
  if (!l.Current(*problem)) {
    const auto build_start = Clock::now();
    l.Build(*problem);
    summary.layout_time_s = Seconds(build_start);
  }
  const int n = l.dimension;
  double* h = l.upper.valuePtr();
  const int nnz = static_cast<int>(l.upper.nonZeros());
  l.linearized_at_solution = false;
  l.gradient.resize(n);
  Eigen::VectorXd& gradient = l.gradient;

  auto evaluate = [&](bool linearize, double* cost) -> bool {
    const auto begin = Clock::now();
    if (linearize) {
      std::fill(h, h + nnz, 0.0);
      gradient.setZero();
    }
    double total = 0.0;
    for (const Layout::Factor& f : l.factors) {
      if (!l.Add(f, linearize, 1.0, h, &gradient, &total)) return false;
    }
    *cost = 0.5 * total;
    summary.linearize_time_s += Seconds(begin);
    return std::isfinite(*cost);
  };

  double cost = 0.0;
  if (!evaluate(true, &cost)) {
    summary.termination = "the residuals cannot be evaluated at the initial values";
    summary.total_time_s = Seconds(start);
    return summary;
  }
  summary.initial_cost = summary.final_cost = cost;
  if (n == 0) {
    l.linearized_at_solution = true;
    l.Snapshot(&l.solved_at);
    summary.termination = "no free variables";
    summary.usable = true;
    summary.total_time_s = Seconds(start);
    return summary;
  }

  std::vector<double> damped(nnz);
  std::vector<double> saved(n + 64);
  Eigen::MatrixXd step;
  bool reuse_factor = false;
  double radius = options_.initial_trust_region_radius;
  double decrease_factor = 2.0;
  while (true) {
    if (gradient.lpNorm<Eigen::Infinity>() <= options_.gradient_tolerance) {
      summary.termination = "gradient tolerance reached";
      break;
    }
    if (summary.iterations >= options_.max_iterations) {
      summary.termination = "iteration budget spent";
      break;
    }
    if (radius < kMinRadius) {
      summary.termination = "trust region below its minimum";
      break;
    }
    ++summary.iterations;
    // (H + diag(H)/radius) δ = −Jᵀr; after a step that gained almost nothing, with the
    // last step's factor (see kReuseBelow).
    const auto factor_start = Clock::now();
    const bool reuse = reuse_factor;
    reuse_factor = false;
    if (reuse) {
      ++summary.reused_factors;
    } else {
      std::copy(h, h + nnz, damped.begin());
      for (int c = 0; c < n; ++c) {
        damped[l.diagonal[c]] +=
            std::clamp(h[l.diagonal[c]], kMinDiagonal, kMaxDiagonal) / radius;
      }
      const SparseCholesky::Matrix matrix{&l.upper, -1, damped.data()};
      const auto analysis_start = Clock::now();
      const bool analyzed = l.cholesky.Analyze(matrix);
      summary.analysis_time_s += Seconds(analysis_start);
      ++summary.factorizations;
      const SparseCholesky::Outcome outcome =
          analyzed ? l.cholesky.Factor(matrix) : SparseCholesky::Outcome::kFailed;
      if (outcome != SparseCholesky::Outcome::kOk) {
        summary.factor_time_s += Seconds(factor_start);
        radius /= decrease_factor;  // as a rejected step
        decrease_factor *= 2.0;
        continue;
      }
    }
    l.cholesky.Solve(-gradient, &step);
    summary.factor_time_s += Seconds(factor_start);
    const Eigen::VectorXd delta = step.col(0);
    // Parameter tolerance on the ambient values of the free variables.
    double x_norm_sq = 0.0;
    for (const Layout::Variable& v : l.variables) {
      for (int i = 0; i < AmbientSize(v.type); ++i) x_norm_sq += v.data[i] * v.data[i];
    }
    if (delta.norm() <= options_.parameter_tolerance *
                            (std::sqrt(x_norm_sq) + options_.parameter_tolerance)) {
      summary.termination = "parameter tolerance reached";
      break;
    }
    // Model decrease −(gᵀδ + ½ δᵀHδ) with the undamped H (its upper triangle).
    Eigen::VectorXd h_delta = Eigen::VectorXd::Zero(n);
    for (int c = 0; c < n; ++c) {
      for (int p = l.upper.outerIndexPtr()[c]; p < l.upper.outerIndexPtr()[c + 1]; ++p) {
        const int r = l.upper.innerIndexPtr()[p];
        h_delta[r] += h[p] * delta[c];
        if (r != c) h_delta[c] += h[p] * delta[r];
      }
    }
    const double model_decrease = -(gradient.dot(delta) + 0.5 * delta.dot(h_delta));
    // The candidate: values saved, then x ⊞ δ in place.
    saved.clear();
    for (const Layout::Variable& v : l.variables) {
      const int ambient_size = AmbientSize(v.type);
      saved.insert(saved.end(), v.data, v.data + ambient_size);
      double plus[7];
      ManifoldPlus(v.type, v.data, delta.data() + v.offset, plus);
      std::copy(plus, plus + ambient_size, v.data);
    }
    double candidate = 0.0;
    const bool finite = evaluate(false, &candidate);
    auto restore = [&] {
      size_t at = 0;
      for (const Layout::Variable& v : l.variables) {
        const int ambient_size = AmbientSize(v.type);
        std::copy(saved.begin() + at, saved.begin() + at + ambient_size, v.data);
        at += ambient_size;
      }
    };
    // Converged: as Ceres, the solve ends at x, not at the candidate (a change below
    // the tolerance), so H and the gradient stay those of the values it returns.
    if (finite && std::abs(cost - candidate) <= options_.function_tolerance * cost) {
      restore();
      summary.termination = "function tolerance reached";
      break;
    }
    const double rho = model_decrease > 0.0 ? (cost - candidate) / model_decrease : -1.0;
    if (finite && rho > kMinRelativeDecrease) {
      ++summary.successful_steps;
      reuse_factor = !reuse && cost - candidate <= kReuseBelow * cost;
      radius = std::min(kMaxRadius,
                        radius / std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3)));
      decrease_factor = 2.0;
      if (!evaluate(true, &cost)) {  // cannot happen: the candidate evaluated
        summary.termination = "the residuals cannot be evaluated";
        summary.final_cost = cost;
        summary.total_time_s = Seconds(start);
        return summary;  // H is not at the values: no System() from this solve
      }
    } else {
      restore();
      radius /= decrease_factor;
      decrease_factor *= 2.0;
    }
  }
  summary.final_cost = cost;
  // Every exit leaves H and the gradient at the returned values: steps are only kept
  // after a relinearization, and a rejected or final candidate is undone.
  l.linearized_at_solution = true;
  l.Snapshot(&l.solved_at);
  summary.usable = true;
  summary.analyses = l.cholesky.analyses() - analyses_before;
  summary.total_time_s = Seconds(start);
  return summary;
}

}  // namespace csslam

namespace csslam {

Status KeptSystemSolver::Marginal(const GraphProblem& problem, const std::vector<Key>& eliminate,
                                  const std::vector<Key>& keep,
                                  const std::vector<FactorId>& excluded,
                                  LinearizedMarginal* marginal) {
  Layout& l = *layout_;
  const Status solved = l.CheckSolved(problem);
  if (!solved.ok()) return solved;
  // Each block's set: 0 eliminated, 1 kept, 2 unlisted (held fixed).
  const int n = l.dimension;
  const int nb = static_cast<int>(l.variables.size());
  std::vector<int> sets(nb, 2);
  std::vector<char> listed(nb, 0);
  std::vector<int> kept_column(n, -1);
  int nk = 0;
  for (const std::vector<Key>* keys : {&eliminate, &keep}) {
    for (const Key key : *keys) {
      const auto it = l.index.find(key);
      if (it == l.index.end()) {
        return Status::Error("kept system: variable " + std::to_string(key) +
                             " is not a free variable of the solved problem");
      }
      if (listed[it->second]) {
        return Status::Error("kept system: variable " + std::to_string(key) + " listed twice");
      }
      listed[it->second] = 1;
      const Layout::Variable& v = l.variables[it->second];
      if (keys == &eliminate) {
        sets[it->second] = 0;
      } else {
        sets[it->second] = 1;
        for (int q = 0; q < v.tangent; ++q) kept_column[v.offset + q] = nk++;
      }
    }
  }
  // The ordering: CAMD on the block pattern, the eliminated blocks first, then the kept
  // ones (the others, held fixed, last and then left out: below). Made and analyzed
  // afresh each call: on the server the history and the pattern both change
  // every cycle, and the factor kept between calls was 40% of the kept system's
  // memory at 10k poses for no reuse.
  std::vector<int> constraints(nb);
  for (int b = 0; b < nb; ++b) constraints[b] = sets[b];
  std::vector<int> block_order(nb);
  SparseCholesky ordering;
  if (nb > 0 && !ordering.ConstrainedAmdOrdering(nb, l.block_starts.data(),
                                                 l.block_pattern.data(), constraints.data(),
                                                 block_order.data())) {
    return Status::Error("marginalization: CAMD ordering failed");
  }
  // H and b of the marginal's factors: the kept ones but `excluded`.
  std::vector<double> h;
  Eigen::VectorXd b;
  const Status without = l.Without(excluded, &h, &b);
  if (!without.ok()) return without;
  int ne = 0;
  for (const Key key : eliminate) ne += l.variables[l.index.at(key)].tangent;
  // The factored system's columns: layout_of[p] is the layout column at place p, the
  // eliminated ones first (CAMD's order), then the kept ones.
  std::vector<int> layout_of;
  layout_of.reserve(n);
  for (const int blk : block_order) {
    if (sets[blk] == 2) continue;
    const Layout::Variable& v = l.variables[blk];
    for (int q = 0; q < v.tangent; ++q) layout_of.push_back(v.offset + q);
  }
  const int m = static_cast<int>(layout_of.size());
  // The trailing block (the kept variables) shifted by s so that it factors whatever
  // the marginal's definiteness (L₁₁ and L₂₁ do not depend on it).
  double largest = 0.0;
  for (int p = ne; p < m; ++p) largest = std::max(largest, std::abs(h[l.diagonal[layout_of[p]]]));
  const double shift = 1.0 + largest;
  for (int p = ne; p < m; ++p) h[l.diagonal[layout_of[p]]] += shift;
  SparseCholeskyOptions factor_options;
  factor_options.ordering = SparseCholeskyOptions::Ordering::kNatural;
  factor_options.postorder = false;  // the ordering kept exactly, its history first
  factor_options.supernodal_if_dense = true;  // read column by column (LLᵀ)
  SparseCholesky cholesky(factor_options);
  // The eliminated and kept variables' system alone, copied out in that order, the
  // others (held fixed) left out: factored after the kept block, they filled in below
  // its dense square, 38% of the factorization's work on M3500's stream
  // (bench/RESULTS.md, "Incremental server, fifth round").
  Eigen::SparseMatrix<double> system;
  l.Restricted(layout_of, h, &system);
  const SparseCholesky::Outcome outcome = cholesky.AnalyzeAndFactor({&system, -1, nullptr});
  if (outcome == SparseCholesky::Outcome::kNotPositiveDefinite &&
      cholesky.failed_column() < ne) {
    return Status::Error(
        "marginalization: the eliminated variables are not determined by their factors "
        "(H_ee not positive definite at column " +
        std::to_string(cholesky.failed_column()) + ")");
  }
  if (outcome != SparseCholesky::Outcome::kOk) {
    return Status::Error("marginalization: CHOLMOD factorization failed");
  }
  std::vector<int> kept(m - ne);
  Eigen::VectorXd pb(m);
  for (int p = 0; p < m; ++p) {
    pb[p] = b[layout_of[p]];
    if (p >= ne) kept[p - ne] = kept_column[layout_of[p]];
  }
  // The reduced gradient: b_K − L_K1 L₁₁⁻¹ b₁ (forward substitution over the eliminated
  // columns).
  const SparseCholesky::Columns columns = cholesky.LowerColumns();
  for (int j = 0; j < ne; ++j) {
    pb[j] /= columns.values[columns.starts[j]];
    for (int e = columns.starts[j] + 1; e < columns.starts[j] + columns.counts[j]; ++e) {
      pb[columns.rows[e]] -= columns.values[e] * pb[j];
    }
  }
  // The information from the factor's trailing block L_KK: L_KK L_KKᵀ = H_KK + s I −
  // L_K1 L_K1ᵀ, so the Schur complement is L_KK L_KKᵀ − s I. Why not Σ over the
  // eliminated columns of their kept entries' outer products (AccumulateSchurTerms):
  // the factorization has just formed that sum in its trailing block, and forming it
  // again was a third of the marginal's time at 10,000 poses (bench/RESULTS.md,
  // "Incremental server, fourth round").
  Eigen::MatrixXd factor = Eigen::MatrixXd::Zero(nk, nk);  // L_KK
  for (int j = 0; j < nk; ++j) {
    const int start = columns.starts[ne + j];
    for (int e = start; e < start + columns.counts[ne + j]; ++e) {
      const int r = columns.rows[e] - ne;
      if (r < nk) factor(r, j) = columns.values[e];
    }
  }
  const Eigen::MatrixXd product = TrailingFactorProduct(factor);
  Eigen::MatrixXd information(nk, nk);
  for (int c = 0; c < nk; ++c) {
    for (int r = c; r < nk; ++r) {
      const double value = product(r, c) - (r == c ? shift : 0.0);
      information(kept[r], kept[c]) = value;
      information(kept[c], kept[r]) = value;
    }
  }
  SetMarginalHeader(problem, keep, marginal);
  marginal->information = std::move(information);
  marginal->gradient.resize(nk);
  for (int p = ne; p < m; ++p) marginal->gradient[kept[p - ne]] = pb[p];
  return Status::Ok();
}

}  // namespace csslam
