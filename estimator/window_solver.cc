#include "estimator/window_solver.h"

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <cstdint>
#include <optional>
#include <string>
#include <tuple>
#include <unordered_map>

#include <Eigen/Cholesky>
#include <glog/logging.h>

#include "estimator/linear/block_cholesky.h"
#include "estimator/linear/factor_assembly.h"
#include "estimator/linear/prior_term.h"
#include "estimator/marginal_prior_cost.h"
#include "estimator/scoped_timer.h"
#include "factors/pose_manifolds.h"

namespace csslam {
namespace {

// One variable's block (ambient at most 7: SE(3)); on the stack, as the per-pair
// products are in every linearization.
using SmallMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, 7, 7>;

// Ceres' trust-region constants (TrustRegionMinimizer / LevenbergMarquardtStrategy).
constexpr double kMinDiagonal = 1e-6;
constexpr double kMaxDiagonal = 1e32;
constexpr double kMaxRadius = 1e16;
constexpr double kMinRelativeDecrease = 1e-3;

// Sorts `entries` ((column, row) pairs with columns in [0, count)) and drops repeats;
// `start` gets each column's range in them and `rows` their rows (a CSC pattern's
// row indices). Bucketed by column (a counting sort, then
// each column's few rows sorted): the setup of every solve builds two such lists of a
// few entries per factor, and one std::sort of them all was a fifth of the setup.
void SortUniqueByColumn(int count, std::vector<std::pair<int, int>>* entries,
                        std::vector<int>* start, std::vector<int>* rows) {
  start->assign(count + 1, 0);
  for (const auto& entry : *entries) ++(*start)[entry.first + 1];
  for (int v = 0; v < count; ++v) (*start)[v + 1] += (*start)[v];
  rows->resize(entries->size());
  for (const auto& entry : *entries) (*rows)[(*start)[entry.first]++] = entry.second;
  // `start` now holds each column's end; walk back to the beginnings while compacting.
  size_t out = 0;
  int begin = 0;
  for (int v = 0; v < count; ++v) {
    const int end = (*start)[v];
    std::sort(rows->begin() + begin, rows->begin() + end);
    const int first = static_cast<int>(out);
    for (int k = begin; k < end; ++k) {
      if (k > begin && (*rows)[k] == (*rows)[k - 1]) continue;
      (*entries)[out] = {v, (*rows)[k]};
      (*rows)[out++] = (*rows)[k];  // out <= k: compacting in place
    }
    (*start)[v] = first;
    begin = end;
  }
  entries->resize(out);
  rows->resize(out);
  (*start)[count] = static_cast<int>(out);
}

// One solve's variables, factors and the sparse pattern of their system. Kept in the
// solver's workspace: the next solve reuses its buffers (no allocation once they are
// large enough) and compares its pattern with the last analyzed one.
class System {
 public:
  // Replaces the previous solve's contents. The free variables are laid out in a
  // fill-reducing order of their block graph (AMD, the prior's variables last), so
  // CHOLMOD factors the system as it is stored (natural ordering: no permuted copies
  // of the matrix in every factorization).
  Status Setup(GraphProblem* problem, BlockCholesky* ordering,
               const std::vector<FactorId>& factors, const std::vector<Key>& variables,
               const LinearizedMarginal* prior);
  int dimension() const { return dimension_; }
  // The prior's trailing dense block starts here (dimension() without a prior).
  int prior_start() const { return prior_start_; }
  // BlockCholesky's block path: 6 when every variable is an SE(3) pose, 3 when every
  // one is an SE(2) pose, else 0.
  int block_size() const { return all_pose3_ ? 6 : all_pose2_ ? 3 : 0; }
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
  using Pair = FactorAssembly::Pair;
  // The free variable index of `key` (-1: constant, -2: free but not in the solve),
  // its data and type.
  int Lookup(Key key, const double** data, VariableType* type);
  // Lays the variables out in a fill-reducing order (AMD on their block graph).
  void Order(int first_prior, BlockCholesky* ordering);
  // The upper triangle's pattern and each pair's slot: where row offset(a) is among
  // the entries of each column of b (the same in all of them).
  void BuildPattern(int first_prior);
  // Adds a factor's JᵀJ block of `pair` (rows of a, columns of b) to the Hessian.
  template <typename Block>
  void AddPair(const Pair& pair, const PlacedVariable& a, const PlacedVariable& b,
               const Block& block);

  GraphProblem* problem_ = nullptr;
  const LinearizedMarginal* prior_ = nullptr;
  std::vector<PlacedVariable> variables_;
  // Every key the solves have met (their variables, the constants their factors
  // touch), kept across solves: its view of the problem, read again once the problem
  // has changed other than by additions (GraphProblem::reshapes), and its place in the
  // current solve. Why: one lookup in a kept table per key and solve instead of a new
  // table and a lookup in the problem (a fifth of a whole-window setup, M3500 W = 300;
  // bench/RESULTS.md, issue 22, "5th round").
  struct Known {
    GraphProblem::VariableView view{};
    std::uint64_t view_epoch = 0;  // current when view_epoch_
    std::uint64_t setup = 0;       // placed in the current solve when setups_
    std::uint64_t prior_mark = 0;  // a key of the current prior when setups_
    int index = -1;                // free variable index (-1 constant), when placed
  };
  // The key's entry, its view current.
  Known& Know(Key key);
  // Places a variable of the solve (once): free ones get the next index.
  void Place(Key key, Known* known);
  std::unordered_map<Key, Known> known_;  // its nodes stay put: `known_of_` points at them
  std::uint64_t known_instance_ = 0;      // the problem they are of
  std::uint64_t known_reshapes_ = 0;
  std::uint64_t view_epoch_ = 1;
  std::uint64_t setups_ = 0;
  std::vector<Known*> known_of_;  // per free variable
  FactorAssembly assembly_;  // the factors' terms, upper-triangle pairs
  int dimension_ = 0;
  int prior_start_ = 0;              // the prior's free block: [prior_start_, dimension_)
  bool all_pose3_ = false;
  bool all_pose2_ = false;
  std::vector<int> prior_variable_;  // per prior block: free variable index or -1
  // Every prior block free with identity Jacobians (SE(2), points: ⊞ and ⊟ are vector
  // addition and subtraction): the trailing block is Λ as it is, added by columns.
  // Why: the per-pair products JᵢᵀΛᵢⱼJⱼ of the general path, over the condensed prior's
  // 1,000-3,000 pairs, were most of a live solve's linearization on M3500.
  bool prior_direct_ = false;
  PriorTerm prior_term_;  // the prior at the current values
  Eigen::SparseMatrix<double> hessian_;
  Eigen::VectorXd gradient_;
  std::vector<int> diagonal_;        // value index of each diagonal entry
  std::vector<double> saved_;        // the variables' ambient values, in order
  // Scratch of Order and BuildPattern, kept for its capacity.
  std::vector<std::pair<int, int>> entries_;  // (column block, row block)
  std::vector<int> scratch_p_, scratch_i_, permutation_, rank_, block_start_, within_;
  std::vector<PlacedVariable> ordered_;
  std::vector<Known*> ordered_known_;
};

System::Known& System::Know(Key key) {
  Known& known = known_[key];  // a new one: view_epoch 0, never current
  if (known.view_epoch != view_epoch_) {
    known.view = problem_->ViewVariable(key);  // checks it exists
    known.view_epoch = view_epoch_;
  }
  return known;
}

void System::Place(Key key, Known* known) {
  if (known->setup == setups_) return;  // listed twice
  known->setup = setups_;
  if (known->view.constant) {
    known->index = -1;
    return;
  }
  known->index = static_cast<int>(variables_.size());
  const VariableType type = known->view.type;
  variables_.push_back(PlacedVariable{key, type, TangentSize(type), AmbientSize(type), 0,
                                      known->view.data, {}});
  known_of_.push_back(known);
}

int System::Lookup(Key key, const double** data, VariableType* type) {
  Known& known = Know(key);
  *data = known.view.data;
  *type = known.view.type;
  if (known.setup == setups_) return known.index;
  return known.view.constant ? -1 : -2;  // -2: a free variable outside the solve
}

void System::Order(int first_prior, BlockCholesky* ordering) {
  const int blocks = first_prior;
  if (blocks < 2) return;
  // The block graph's upper triangle among the non-prior variables (the prior's are
  // eliminated last anyway: its block is dense).
  entries_.clear();
  for (int f = 0; f < assembly_.factors(); ++f) {
    const int count = assembly_.blocks(f);
    for (int a = 0; a < count; ++a) {
      const int va = assembly_.variable(f, a);
      if (va < 0 || va >= blocks) continue;
      for (int b = 0; b < count; ++b) {
        const int vb = assembly_.variable(f, b);
        if (vb > va && vb < blocks) entries_.emplace_back(vb, va);
      }
    }
  }
  SortUniqueByColumn(blocks, &entries_, &scratch_p_, &scratch_i_);
  if (scratch_i_.empty()) scratch_i_.push_back(0);  // CHOLMOD wants a non-null array
  permutation_.resize(blocks);
  CHECK(ordering->AmdOrdering(blocks, scratch_p_.data(), scratch_i_.data(), permutation_.data()))
      << "AMD ordering failed";
  // Variable permutation_[k] goes to place k; the factors' blocks follow.
  rank_.resize(variables_.size());
  for (int k = 0; k < static_cast<int>(variables_.size()); ++k) rank_[k] = k;
  for (int k = 0; k < blocks; ++k) rank_[permutation_[k]] = k;
  ordered_.clear();
  ordered_known_.clear();
  for (int k = 0; k < blocks; ++k) {
    ordered_.push_back(variables_[permutation_[k]]);
    ordered_known_.push_back(known_of_[permutation_[k]]);
  }
  for (size_t v = blocks; v < variables_.size(); ++v) {
    ordered_.push_back(variables_[v]);
    ordered_known_.push_back(known_of_[v]);
  }
  variables_.swap(ordered_);
  known_of_.swap(ordered_known_);
  for (size_t v = 0; v < known_of_.size(); ++v) known_of_[v]->index = static_cast<int>(v);
  assembly_.Renumber(rank_);
}

void System::BuildPattern(int first_prior) {
  // Per column block, its row blocks: itself, its factors' earlier variables, the
  // earlier ones of the prior's dense block. Variable indices are in offset order, so
  // sorted blocks are sorted rows, and the diagonal block comes last in its columns.
  const int count = static_cast<int>(variables_.size());
  entries_.clear();
  for (int v = 0; v < count; ++v) {
    entries_.emplace_back(v, v);
    if (v >= first_prior) {
      for (int u = first_prior; u < v; ++u) entries_.emplace_back(v, u);
    }
  }
  for (int f = 0; f < assembly_.factors(); ++f) {
    for (auto pair = assembly_.pairs_begin(f); pair != assembly_.pairs_end(f); ++pair) {
      entries_.emplace_back(assembly_.variable(f, pair->b), assembly_.variable(f, pair->a));
    }
  }
  SortUniqueByColumn(count, &entries_, &block_start_, &scratch_i_);
  within_.resize(entries_.size());
  std::vector<int>& columns = scratch_p_;
  columns.assign(dimension_ + 1, 0);
  for (int v = 0; v < count; ++v) {
    int above = 0;  // rows of the off-diagonal blocks
    for (int e = block_start_[v]; e < block_start_[v + 1]; ++e) {
      within_[e] = above;
      const int u = entries_[e].second;
      if (u != v) above += variables_[u].tangent;
    }
    const int offset = variables_[v].offset;
    for (int c = 0; c < variables_[v].tangent; ++c) {
      columns[offset + c + 1] = columns[offset + c] + above + c + 1;
    }
  }
  hessian_.resize(dimension_, dimension_);
  hessian_.resizeNonZeros(columns[dimension_]);
  std::copy(columns.begin(), columns.end(), hessian_.outerIndexPtr());
  int* inner = hessian_.innerIndexPtr();
  for (int v = 0; v < count; ++v) {
    const int offset = variables_[v].offset;
    for (int c = 0; c < variables_[v].tangent; ++c) {
      int at = columns[offset + c];
      for (int e = block_start_[v]; e < block_start_[v + 1]; ++e) {
        const PlacedVariable& u = variables_[entries_[e].second];
        const int rows = entries_[e].second == v ? c + 1 : u.tangent;
        for (int r = 0; r < rows; ++r) inner[at++] = u.offset + r;
      }
    }
  }
  for (int f = 0; f < assembly_.factors(); ++f) {
    for (auto pair = assembly_.pairs_begin(f); pair != assembly_.pairs_end(f); ++pair) {
      const int va = assembly_.variable(f, pair->a);
      const int vb = assembly_.variable(f, pair->b);
      const auto at = std::lower_bound(entries_.begin() + block_start_[vb],
                                       entries_.begin() + block_start_[vb + 1],
                                       std::make_pair(vb, va));
      pair->slot = within_[at - entries_.begin()];
    }
  }
}

Status System::Setup(GraphProblem* problem, BlockCholesky* ordering,
                     const std::vector<FactorId>& factors, const std::vector<Key>& variables,
                     const LinearizedMarginal* prior) {
  problem_ = problem;
  prior_ = (prior != nullptr && !prior->empty()) ? prior : nullptr;
  variables_.clear();
  known_of_.clear();
  prior_variable_.clear();
  dimension_ = 0;
  ++setups_;
  const size_t placed = variables.size() + (prior_ != nullptr ? prior_->keys.size() : 0);
  if (problem->instance() != known_instance_ || known_.size() > 2 * placed + 256) {
    known_.clear();  // another problem, or too many keys no longer met: start again
    known_instance_ = problem->instance();
  }
  if (problem->reshapes() != known_reshapes_) {
    ++view_epoch_;  // a variable may be gone or another constness: views again
    known_reshapes_ = problem->reshapes();
  }
  // The prior's variables last, in its block order: its dense block is then one
  // contiguous trailing block of the system.
  if (prior_ != nullptr) {
    for (const Key key : prior_->keys) Know(key).prior_mark = setups_;
  }
  for (const Key key : variables) {
    Known& known = Know(key);
    if (known.prior_mark != setups_) Place(key, &known);
  }
  const int first_prior = static_cast<int>(variables_.size());
  if (prior_ != nullptr) {
    for (const Key key : prior_->keys) Place(key, &Know(key));
  }
  // The factors' blocks, in variable indices before the ordering.
  const Status status = assembly_.Setup(
      problem, factors,
      [this](Key key, const double** data, VariableType* type) {
        return Lookup(key, data, type);
      });
  if (!status.ok()) return Status::Error("window solver: " + status.message());
  Order(first_prior, ordering);
  int saved = 0;
  for (PlacedVariable& variable : variables_) {
    variable.offset = dimension_;
    dimension_ += variable.tangent;
    saved += variable.ambient;
  }
  saved_.resize(saved);
  all_pose3_ = std::all_of(variables_.begin(), variables_.end(),
                           [](const PlacedVariable& variable) {
                             return variable.type == VariableType::kPose3;
                           });
  all_pose2_ = std::all_of(variables_.begin(), variables_.end(),
                           [](const PlacedVariable& variable) {
                             return variable.type == VariableType::kPose2;
                           });
  prior_start_ = first_prior < static_cast<int>(variables_.size())
                     ? variables_[first_prior].offset
                     : dimension_;
  if (prior_ != nullptr) {
    for (const Key key : prior_->keys) {
      const Known& known = known_.at(key);
      prior_variable_.push_back(known.index < 0 ? -1 : known.index);
    }
  }
  prior_direct_ = prior_ != nullptr && dimension_ - prior_start_ == prior_->TangentDimension();
  for (size_t i = 0; prior_direct_ && i < prior_variable_.size(); ++i) {
    prior_direct_ = prior_variable_[i] >= 0 && PlusJacobianIsIdentity(prior_->types[i]);
  }
  assembly_.BuildPairs(false);
  BuildPattern(first_prior);
  diagonal_.resize(dimension_);
  for (int c = 0; c < dimension_; ++c) diagonal_[c] = hessian_.outerIndexPtr()[c + 1] - 1;
  gradient_.resize(dimension_);
  return Status::Ok();
}

template <typename Block>
void System::AddPair(const Pair& pair, const PlacedVariable& a, const PlacedVariable& b,
                     const Block& block) {
  const bool diagonal = &a == &b;
  const int* start = hessian_.outerIndexPtr() + b.offset;
  double* values = hessian_.valuePtr();
  for (int c = 0; c < b.tangent; ++c) {
    const int rows = diagonal ? c + 1 : a.tangent;
    double* column = values + start[c] + pair.slot;
    for (int r = 0; r < rows; ++r) column[r] += block(r, c);
  }
}

bool System::Evaluate(bool linearize, double* cost) {
  *cost = 0.0;
  if (linearize) {
    std::fill(hessian_.valuePtr(), hessian_.valuePtr() + hessian_.nonZeros(), 0.0);
    gradient_.setZero();
    assembly_.UpdatePlusJacobians(&variables_);
  }
  double* values = hessian_.valuePtr();
  if (!assembly_.Evaluate(variables_, cost, linearize ? &gradient_ : nullptr,
                          [this](const Pair& pair, const PlacedVariable& a,
                                 const PlacedVariable& b, const auto& block) {
                            AddPair(pair, a, b, block);
                          })) {
    return false;
  }
  if (prior_ == nullptr) return std::isfinite(*cost);
  // ½δᵀΛδ + gᵀδ with δ = x ⊟ x̄ per block; gradient Jᵀ(Λδ + g), Hessian JᵀΛJ with J
  // the tangent Jacobian of the Minus map at x (block diagonal).
  const int n = prior_->TangentDimension();
  *cost += prior_term_.Evaluate(
      *prior_, *problem_,
      [this](int i) {
        return prior_variable_[i] >= 0 ? &variables_[prior_variable_[i]].plus_jacobian
                                       : nullptr;
      },
      linearize && !prior_direct_);
  const Eigen::VectorXd& pull = prior_term_.pull();
  if (!linearize) return std::isfinite(*cost);
  if (prior_direct_) {
    gradient_.tail(n) += pull;
    for (int c = 0; c < n; ++c) {
      // Column prior_start_ + c: its rows prior_start_ .. the diagonal are its last.
      double* column = values + hessian_.outerIndexPtr()[prior_start_ + c + 1] - (c + 1);
      const double* source = prior_->information.data() + static_cast<std::ptrdiff_t>(c) * n;
      for (int r = 0; r <= c; ++r) column[r] += source[r];
    }
    return std::isfinite(*cost);
  }
  for (size_t j = 0; j < prior_->keys.size(); ++j) {
    if (prior_variable_[j] < 0) continue;
    const PlacedVariable& vj = variables_[prior_variable_[j]];
    const int nj = TangentSize(vj.type);
    prior_term_.AddGradient(static_cast<int>(j), gradient_.segment(vj.offset, nj));
    for (size_t i = 0; i <= j; ++i) {
      if (prior_variable_[i] < 0) continue;
      const PlacedVariable& vi = variables_[prior_variable_[i]];
      const int ni = TangentSize(vi.type);
      const SmallMatrix block =
          prior_term_.Curvature(static_cast<int>(i), static_cast<int>(j));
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
  double* saved = saved_.data();
  for (PlacedVariable& variable : variables_) {
    std::copy(variable.data, variable.data + variable.ambient, saved);
    ManifoldPlus(variable.type, saved, delta.data() + variable.offset, variable.data);
    saved += variable.ambient;
  }
}

void System::Restore() {
  const double* saved = saved_.data();
  for (PlacedVariable& variable : variables_) {
    std::copy(saved, saved + variable.ambient, variable.data);
    saved += variable.ambient;
  }
}

double System::ValueNorm() const {
  double squared = 0.0;
  for (const PlacedVariable& variable : variables_) {
    squared += Eigen::Map<const Eigen::VectorXd>(variable.data, variable.ambient).squaredNorm();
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

struct WindowSolver::Workspace {
  System system;
  // The system's factorization: its prior's trailing dense block apart when at least
  // WindowSolverOptions::min_dense_dimension; the analysis reused while the next solves'
  // patterns are the same (e.g. a second solve on the same window).
  BlockCholesky cholesky;
  std::vector<double> damped;
  Eigen::VectorXd delta;
};

WindowSolver::WindowSolver() : workspace_(std::make_unique<Workspace>()) {}
WindowSolver::~WindowSolver() = default;

bool WindowSolverOptions::IsValid(std::string* error) const {
  auto fail = [error](const std::string& reason) {
    *error = reason;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(function_tolerance >= 0.0) || !std::isfinite(function_tolerance)) {
    return fail("function_tolerance must be finite and >= 0");
  }
  if (!(parameter_tolerance >= 0.0) || !std::isfinite(parameter_tolerance)) {
    return fail("parameter_tolerance must be finite and >= 0");
  }
  if (!(initial_trust_region_radius > 0.0) || !std::isfinite(initial_trust_region_radius)) {
    return fail("initial_trust_region_radius must be finite and > 0");
  }
  if (!(reuse_factorization_below >= 0.0) || !std::isfinite(reuse_factorization_below)) {
    return fail("reuse_factorization_below must be finite and >= 0");
  }
  return true;
}

std::string WindowSolverSummary::BriefReport() const {
  char line[256];
  std::snprintf(line, sizeof(line),
                "window solver: %d iterations (%d successful), %d factorizations, cost "
                "%.6e -> %.6e, %s, %.3f ms",
                iterations, successful_iterations, factorizations, initial_cost, final_cost,
                converged ? "converged" : stopped ? "stopped by the caller" : "iteration budget",
                1e3 * total_time_s);
  return line;
}

int WindowSolver::analyses() const { return workspace_->cholesky.analyses(); }

Status WindowSolver::Solve(GraphProblem* problem, const std::vector<FactorId>& factors,
                             const std::vector<Key>& variables,
                             const LinearizedMarginal* prior, const WindowSolverOptions& options,
                             WindowSolverSummary* summary) {
  std::string invalid;
  CHECK(options.IsValid(&invalid)) << "WindowSolverOptions: " << invalid;
  *summary = WindowSolverSummary();
  const ScopedTimer total_timer(&summary->total_time_s);
  Workspace& workspace = *workspace_;
  System& system = workspace.system;
  Status status;
  {
    const ScopedTimer timer(&summary->setup_time_s);
    status = system.Setup(problem, &workspace.cholesky, factors, variables, prior);
  }
  if (!status.ok()) return status;
  const int n = system.dimension();
  double cost = 0.0;
  auto linearize = [&]() {
    const ScopedTimer timer(&summary->linearization_time_s);
    return system.Evaluate(true, &cost);
  };
  if (!linearize()) {
    return Status::Error("window solver: a factor cannot be evaluated at the start");
  }
  summary->initial_cost = summary->final_cost = cost;
  if (n == 0) {
    summary->converged = true;
    return Status::Ok();
  }
  Eigen::SparseMatrix<double>& hessian = system.hessian();
  std::vector<double>& damped = workspace.damped;
  damped.resize(hessian.nonZeros());
  hessian.makeCompressed();
  {
    const ScopedTimer timer(&summary->analysis_time_s);
    workspace.cholesky.Analyze(hessian, system.prior_start(), options.min_dense_dimension,
                               system.block_size());
  }
  summary->dense_dimension = workspace.cholesky.dense_dimension();
  double radius = options.initial_trust_region_radius;
  double decrease_factor = 2.0;
  Eigen::VectorXd& delta = workspace.delta;
  delta.resize(n);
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
      {
        const ScopedTimer timer(&summary->factorization_time_s);
        solved = workspace.cholesky.Factor(hessian, damped.data());
      }
      ++summary->factorizations;
      refactor = false;
      stale = false;
    }
    double model_decrease = 0.0;
    if (solved) {
      const ScopedTimer timer(&summary->linear_solve_time_s);
      solved = workspace.cholesky.Solve(-system.gradient(), &delta);
      // The current point's quadratic model, whichever system gave the step.
      if (solved) {
        model_decrease = -(system.gradient().dot(delta) + 0.5 * system.Quadratic(delta));
      }
    }
    if (solved) {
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
      bool evaluated = false;
      {
        const ScopedTimer timer(&summary->evaluation_time_s);
        evaluated = system.Evaluate(false, &new_cost);
      }
      if (evaluated) {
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
    if (options.stop_after_step && options.stop_after_step()) {
      summary->stopped = true;
      break;
    }
    if (std::abs(change) <= options.function_tolerance * std::abs(cost)) {
      summary->converged = true;
      break;
    }
    // Jacobians at the accepted point (its residuals evaluated already).
    if (summary->iterations < options.max_iterations && !linearize()) break;
    stale = true;
    refactor = delta.lpNorm<Eigen::Infinity>() > options.reuse_factorization_below;
  }
  summary->final_cost = cost;
  return Status::Ok();
}

}  // namespace csslam
