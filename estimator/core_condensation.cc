#include "estimator/core_condensation.h"

#include <algorithm>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_set>

#include <Eigen/Cholesky>
#include <glog/logging.h>

#include "estimator/linear/schur_complement.h"
#include "estimator/linear/sparse_cholesky.h"
#include "estimator/linear/block_sparse_cholesky.h"
#include "estimator/linear/dense_cholesky.h"
#include "estimator/linear/normal_equations.h"
#include "estimator/scoped_timer.h"
#include "factors/pose_manifolds.h"

namespace csslam {
namespace {

// Factors the upper triangle `a`, keeping the analysis while the pattern holds (a
// relinearized core has the same factors, so the same pattern); false unless positive
// definite.
bool Factored(SparseCholesky& cholesky, Eigen::SparseMatrix<double>& a) {
  return cholesky.AnalyzeAndFactor({&a}) == SparseCholesky::Outcome::kOk;
}

}  // namespace

struct CondensedCore::Elimination {
  SparseCholesky cholmod;          // H_EE
  std::vector<int> position;       // core tangent index -> [E, T] index
  std::vector<Key> kept;           // T, in order
  Eigen::MatrixXd h_et;            // H_ET
  Eigen::VectorXd b_e;
};

struct CondensedCore::Covariance {
  // Sparse model: H by CHOLMOD; or, when priors make part of it dense (hybrid), H
  // permuted to [S, D] (position: core tangent index -> permuted index) with D the
  // priors' variables and then `trailing`: CHOLMOD factors the sparse H_SS, DenseCholesky
  // the dense Schur complement H_DD − H_DS H_SS⁻¹ H_SD, so that the Schur complement
  // onto `trailing` is L_TT L_TTᵀ. Why: CHOLMOD's factorization of the dense prior
  // block ran at ~2 GFlop/s here (simplicial, or supernodal on Debian's generic
  // ATLAS), Eigen's blocked LLT at 12-16; and T read off the factor needs no solves.
  SparseCholesky cholmod;
  bool hybrid = false;
  int s_size = 0;                     // |S|: permuted indices below it are sparse
  // Hybrid: S ordered by the connected components of its graph, H_SS block diagonal,
  // each block factored apart (block b spans [block_start[b], block_start[b + 1])).
  // Why: D cuts M3500's core into 13-63 pieces; one factor of all of H_SS made every
  // column of H_SD a solve through all of S, 94-97% of it zeros on the slowest
  // relinearizations (2.3-2.9 ms of their 7-9).
  std::vector<std::unique_ptr<SparseCholesky>> blocks;
  // SE(3) components: factored by BlockSparseCholesky (6 x 6 blocks, their variables
  // in an AMD order of the component's block graph) instead of CHOLMOD, where the
  // entry `blocked` marks. Why: sphere2500's cores (1,200-1,500 sparse dimensions, a
  // 600-column coupling) spent 95 ms of a 130 ms relinearization in CHOLMOD's
  // simplicial solves for H_SS⁻¹ H_SD (bench/RESULTS.md, "Right in 3D, fourth round").
  std::vector<std::unique_ptr<BlockSparseCholesky>> pose_blocks;
  std::vector<char> blocked;
  std::vector<int> block_start;
  // H_bb⁻¹ b for block b.
  Eigen::MatrixXd SolveBlock(size_t k, const Eigen::MatrixXd& b) {
    if (k < blocked.size() && blocked[k]) {
      Eigen::MatrixXd x;
      pose_blocks[k]->Solve(b, &x);
      return x;
    }
    return blocks[k]->Solve(b);
  }
  Eigen::SparseMatrix<double> h_sd;   // H_SD (|S| x |D|)
  // Dense model: the LLT of H permuted to [E, trailing], as above with S empty.
  bool dense = false;
  // Dense model: the LLT of H; hybrid: of the Schur complement. Factored in place in
  // `factor` (its lower triangle), which a relinearized model reuses: no 2 MB
  // allocation, zeroing and copy per relinearization (M3500's boundary).
  Eigen::MatrixXd factor;
  DenseCholesky cholesky;
  bool FactorDense() { return cholesky.Factor(&factor); }
  std::vector<int> position;
  std::vector<Key> trailing;
  Eigen::VectorXd mean;  // μ = −H⁻¹b
  // mean from the model's b; false when it is not finite.
  bool SetMean(const Eigen::VectorXd& b) {
    Eigen::MatrixXd rhs = -b;
    mean = Solve(rhs);
    return mean.allFinite();
  }
  // H_SS⁻¹ b in place, block by block, on the blocks `needed` marks (null: all). A
  // block whose part of b is zero is skipped: its solution is exactly zero.
  void SolveSparse(Eigen::MatrixXd& b, const std::vector<char>* needed = nullptr) {
    for (size_t k = 0; k < blocks.size(); ++k) {
      if (needed != nullptr && !(*needed)[k]) continue;
      const int start = block_start[k], size = block_start[k + 1] - start;
      if (!(b.middleRows(start, size).array() != 0.0).any()) continue;
      const Eigen::MatrixXd piece = b.middleRows(start, size);
      b.middleRows(start, size) = SolveBlock(k, piece);
    }
  }
  // H⁻¹ rhs.
  Eigen::MatrixXd Solve(Eigen::MatrixXd& rhs) { return SolveRows(rhs, nullptr); }
  // The rows `rows` (core tangent indices, in that order; null: all, in order) of
  // H⁻¹ rhs. Why: growing T needs Σ on T and the added variables only, and in a hybrid
  // model those rows need the sparse blocks that hold them or that rhs touches, not
  // the 13-67 pieces of all of S (0.36 ms median, 1 ms at worst, on M3500's steps).
  Eigen::MatrixXd SolveRows(Eigen::MatrixXd& rhs, const std::vector<int>* rows) {
    const int n = static_cast<int>(rhs.rows());
    Eigen::MatrixXd solution;
    if (!dense && !hybrid) {
      solution = cholmod.Solve(rhs);
    } else {
      Eigen::MatrixXd permuted(n, rhs.cols());
      for (int i = 0; i < n; ++i) permuted.row(position[i]) = rhs.row(i);
      if (dense) {
        cholesky.SolveInPlace(permuted);
      } else {
        // [H_SS H_SD; H_DS H_DD] x = b by block elimination.
        const int nd = n - s_size;
        Eigen::MatrixXd y_s = permuted.topRows(s_size);
        SolveSparse(y_s);
        Eigen::MatrixXd x_d = permuted.bottomRows(nd) - h_sd.transpose() * y_s;
        cholesky.SolveInPlace(x_d);
        Eigen::MatrixXd coupling = h_sd * x_d;
        std::vector<char> needed;
        if (rows != nullptr) {
          needed.assign(blocks.size(), 0);
          for (const int row : *rows) {
            const int p = position[row];
            if (p >= s_size) continue;
            const auto next = std::upper_bound(block_start.begin(), block_start.end(), p);
            needed[next - block_start.begin() - 1] = 1;
          }
        }
        SolveSparse(coupling, rows != nullptr ? &needed : nullptr);
        permuted.topRows(s_size) = y_s - coupling;  // right on the needed blocks
        permuted.bottomRows(nd) = x_d;
      }
      solution.resize(n, rhs.cols());
      for (int i = 0; i < n; ++i) solution.row(i) = permuted.row(position[i]);
    }
    if (rows == nullptr) return solution;
    Eigen::MatrixXd out(rows->size(), rhs.cols());
    for (size_t i = 0; i < rows->size(); ++i) out.row(i) = solution.row((*rows)[i]);
    return out;
  }
  std::int64_t Bytes() const {
    if (!dense && !hybrid) return cholmod.Bytes();
    std::int64_t bytes = static_cast<std::int64_t>(factor.size()) * sizeof(double) +
                         static_cast<std::int64_t>(position.size()) * sizeof(int);
    if (hybrid) {
      for (size_t k = 0; k < blocks.size(); ++k) {
        bytes += k < blocked.size() && blocked[k] ? pose_blocks[k]->Bytes() : blocks[k]->Bytes();
      }
      bytes += static_cast<std::int64_t>(block_start.size()) * sizeof(int) +
               static_cast<std::int64_t>(h_sd.nonZeros()) *
                   static_cast<std::int64_t>(sizeof(double) + sizeof(int));
    }
    return bytes;
  }
};

CondensedCore::CondensedCore(const CondensedCoreOptions& options) : options_(options) {}
CondensedCore::~CondensedCore() = default;

void CondensedCore::Clear() {
  factors_.clear();
  priors_.clear();
  original_priors_.clear();
  elimination_.reset();
  covariance_.reset();
  kept_ = LinearizedMarginal();
  kept_mean_.resize(0);
  variables_.clear();
  all_.clear();
  keys_.clear();
  offset_.clear();
  point_.clear();
  hessian_ = Eigen::SparseMatrix<double>();
  hessian_has_priors_ = false;
  prior_block_ = Eigen::MatrixXd();
  prior_keys_.clear();
  prior_offset_.clear();
  dense_hessian_ = Eigen::MatrixXd();
  dense_ = false;
  gradient_ = Eigen::VectorXd();
  recentered_ = false;
  jacobians_.clear();
}

Status CondensedCore::Build(const GraphProblem& problem, const std::vector<Key>& variables,
                            const std::vector<FactorId>& factors,
                            const std::vector<const LinearizedMarginal*>& priors) {
  std::vector<LinearizedMarginal> copies;
  bool identity = true;
  for (const LinearizedMarginal* prior : priors) {
    copies.push_back(*prior);
    for (const VariableType type : prior->types) identity &= PlusJacobianIsIdentity(type);
  }
  std::vector<LinearizedMarginal> originals;
  if (!identity) originals = copies;
  const Status status =
      BuildModel(problem, variables, factors, std::move(copies), Eigen::MatrixXd());
  original_priors_ = std::move(originals);
  return status;
}

std::function<int(Key)> CondensedCore::Placement() const {
  return [this](Key key) {
    const auto offset = offset_.find(key);
    return offset == offset_.end() ? -1 : offset->second;  // constant: -1
  };
}

void CondensedCore::AddPriorGradients() {
  const TangentPlacement placement = Placement();
  for (const LinearizedMarginal& prior : priors_) AddPriorGradient(prior, placement, &gradient_);
}

Status CondensedCore::BuildModel(const GraphProblem& problem, std::vector<Key> variables,
                                 std::vector<FactorId> factors,
                                 std::vector<LinearizedMarginal> priors,
                                 Eigen::MatrixXd prior_block) {
  Clear();
  variables_ = std::move(variables);
  factors_ = std::move(factors);
  priors_ = std::move(priors);
  int dimension = 0;
  for (const Key key : variables_) {
    if (!problem.HasVariable(key)) {
      return Status::Error("core: unknown variable " + std::to_string(key));
    }
    all_[key] = problem.Type(key);
    if (problem.IsConstant(key)) continue;
    keys_.push_back(key);
    offset_[key] = dimension;
    point_[key] = problem.Value(key);
    dimension += TangentSize(problem.Type(key));
  }
  gradient_ = Eigen::VectorXd::Zero(dimension);
  // Dense storage when the priors alone fill nearly all of H (a summary's prior dense
  // on a boundary that spans the core): CHOLMOD's simplicial factorization of a dense
  // matrix runs at a fraction of Eigen's blocked LLT. Not at a quarter: on M3500 the
  // prior covers half of the core's 900 dimensions, and the dense LLT of all 900
  // (38-52 ms) lost to CHOLMOD's factorization of the dense half.
  {
    std::int64_t prior_entries = 0;
    for (const LinearizedMarginal& prior : priors_) {
      std::int64_t free = 0;
      for (size_t i = 0; i < prior.keys.size(); ++i) {
        if (offset_.count(prior.keys[i]) > 0) free += TangentSize(prior.types[i]);
      }
      prior_entries += free * free;
    }
    const std::int64_t n = dimension;
    dense_ = n > 0 && n <= kMaxDenseDimension && 5 * prior_entries >= 4 * n * n;
  }
  if (dense_) dense_hessian_ = Eigen::MatrixXd::Zero(dimension, dimension);
  // Sparse model: the priors' free variables, in the order they first appear, index
  // prior_block_ (reused when given at their size: Relinearize keeps the curvature).
  int prior_dimension = 0;
  if (!dense_) {
    for (const LinearizedMarginal& prior : priors_) {
      for (const Key key : prior.keys) {
        if (offset_.count(key) == 0 || prior_offset_.count(key) > 0) continue;
        prior_keys_.push_back(key);
        prior_offset_[key] = prior_dimension;
        prior_dimension += TangentSize(all_.at(key));
      }
    }
  }
  const bool reuse_prior_block = !dense_ && prior_block.rows() == prior_dimension &&
                                 prior_block.cols() == prior_dimension;
  // One prior whose every variable is free spans the block in its own order (the
  // offsets above are its own): the block is its Λ as it is. Why: a device's summary
  // holds one dense prior; adding it into a zeroed block pair by pair was 10-17 ms of
  // an SE(3) relinearization on grid3d's 1,800-dimensional boundary (bench/RESULTS.md,
  // "Right in 3D, seventh round").
  const bool whole_prior = !dense_ && !reuse_prior_block && priors_.size() == 1 &&
                           priors_[0].TangentDimension() == prior_dimension;
  if (!dense_) {
    if (reuse_prior_block) {
      prior_block_ = std::move(prior_block);
    } else if (whole_prior) {
      prior_block_ = priors_[0].information;
    } else {
      prior_block_ = Eigen::MatrixXd::Zero(prior_dimension, prior_dimension);
    }
  }
  std::vector<Eigen::Triplet<double>> triplets;
  auto add_block = [&](int row, int col, const Eigen::MatrixXd& block) {
    if (dense_) {
      dense_hessian_.block(row, col, block.rows(), block.cols()) += block;
      return;
    }
    for (int c = 0; c < block.cols(); ++c) {
      for (int r = 0; r < block.rows(); ++r) {
        if (block(r, c) != 0.0) triplets.emplace_back(row + r, col + c, block(r, c));
      }
    }
  };
  for (const FactorId id : factors_) {
    for (const Key key : problem.FactorKeys(id)) {
      if (all_.count(key) == 0) {
        return Status::Error("core: factor " + std::to_string(id) + " leaves the core");
      }
    }
  }
  const Status linearized = AddFactorNormalEquations(
      problem, factors_, Placement(), &gradient_,
      // Column-major copies of the blocks: the core's JᵀJ rounds as it always has.
      [&](int row, int col, const Eigen::MatrixXd& ja, const Eigen::MatrixXd& jb) {
        add_block(row, col, ja.transpose() * jb);
      },
      options_.keep_jacobians ? &jacobians_ : nullptr);
  if (!linearized.ok()) return Status::Error("core: " + linearized.message());
  const TangentPlacement prior_placement = [this](Key key) {
    const auto offset = prior_offset_.find(key);
    return offset == prior_offset_.end() ? -1 : offset->second;
  };
  for (const LinearizedMarginal& prior : priors_) {
    for (const Key key : prior.keys) {
      if (all_.count(key) == 0) {
        return Status::Error("core: prior on " + std::to_string(key) + " outside the core");
      }
    }
    // Dense: into H; sparse: into the priors' own block, unless it is reused.
    if (dense_) {
      AddPriorInformation(prior, Placement(), [&](int row, int col, const auto& block) {
        dense_hessian_.block(row, col, block.rows(), block.cols()) += block;
      });
    } else if (!reuse_prior_block && !whole_prior) {
      AddPriorInformation(prior, prior_placement, [&](int row, int col, const auto& block) {
        prior_block_.block(row, col, block.rows(), block.cols()) += block;
      });
    }
  }
  AddPriorGradients();
  if (!dense_) {
    hessian_.resize(dimension, dimension);
    hessian_.setFromTriplets(triplets.begin(), triplets.end());
  }
  return Status::Ok();
}

void CondensedCore::AddPriorsToHessian() {
  if (dense_ || hessian_has_priors_ || prior_block_.size() == 0) return;
  hessian_has_priors_ = true;
  std::vector<Eigen::Triplet<double>> triplets;
  for (const Key col_key : prior_keys_) {
    const int pc = prior_offset_.at(col_key), hc = offset_.at(col_key);
    for (int c = 0; c < TangentSize(all_.at(col_key)); ++c) {
      for (const Key row_key : prior_keys_) {
        const int pr = prior_offset_.at(row_key), hr = offset_.at(row_key);
        for (int r = 0; r < TangentSize(all_.at(row_key)); ++r) {
          const double value = prior_block_(pr + r, pc + c);
          if (value != 0.0) triplets.emplace_back(hr + r, hc + c, value);
        }
      }
    }
  }
  Eigen::SparseMatrix<double> priors(hessian_.rows(), hessian_.cols());
  priors.setFromTriplets(triplets.begin(), triplets.end());
  hessian_ += priors;
}

Status CondensedCore::Marginal(const std::vector<Key>& keep,
                               LinearizedMarginal* marginal) {
  *marginal = LinearizedMarginal();
  elimination_.reset();
  if (dense_ && hessian_.nonZeros() == 0 && dense_hessian_.size() > 0) {
    hessian_ = dense_hessian_.sparseView();
  }
  AddPriorsToHessian();
  // New tangent index of every core coordinate: eliminated first, then kept.
  const int n = static_cast<int>(gradient_.size());
  std::vector<int> position(n, -1);
  std::unordered_set<Key> kept;
  int nt = 0;
  for (const Key key : keep) {
    if (all_.count(key) == 0) {
      return Status::Error("core: kept variable " + std::to_string(key) + " not in the core");
    }
    const auto offset = offset_.find(key);
    if (offset == offset_.end() || !kept.insert(key).second) continue;  // constant/twice
    const VariableType type = all_.at(key);
    marginal->keys.push_back(key);
    marginal->types.push_back(type);
    nt += TangentSize(type);
  }
  const int ne = n - nt;
  {
    int e = 0, t = ne;
    for (const Key key : keys_) {
      if (kept.count(key) > 0) continue;  // kept blocks go last, in `keep` order
      for (int i = 0; i < TangentSize(all_.at(key)); ++i) position[offset_.at(key) + i] = e++;
    }
    for (const Key key : marginal->keys) {
      for (int i = 0; i < TangentSize(all_.at(key)); ++i) position[offset_.at(key) + i] = t++;
    }
  }
  int ambient = 0;
  for (const Key key : marginal->keys) ambient += static_cast<int>(point_.at(key).size());
  marginal->linearization_point.resize(ambient);
  ambient = 0;
  for (const Key key : marginal->keys) {
    const Eigen::VectorXd& value = point_.at(key);
    marginal->linearization_point.segment(ambient, value.size()) = value;
    ambient += static_cast<int>(value.size());
  }
  // Split H into H_EE (upper triangle, sparse), H_ET and H_TT (dense: T is small).
  std::vector<Eigen::Triplet<double>> ee;
  Eigen::MatrixXd et = Eigen::MatrixXd::Zero(ne, nt + 1);  // [H_ET | b_E]
  Eigen::MatrixXd tt = Eigen::MatrixXd::Zero(nt, nt);
  Eigen::VectorXd bt(nt);
  double largest_diagonal = 0.0;
  for (int col = 0; col < hessian_.outerSize(); ++col) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(hessian_, col); it; ++it) {
      const int r = position[it.row()], c = position[col];
      if (r < ne && c < ne) {
        if (r <= c) ee.emplace_back(r, c, it.value());
        if (r == c) largest_diagonal = std::max(largest_diagonal, std::abs(it.value()));
      } else if (r < ne) {
        et(r, c - ne) = it.value();
      } else if (c >= ne) {
        tt(r - ne, c - ne) = it.value();
      }
    }
  }
  for (int i = 0; i < n; ++i) {
    const int p = position[i];
    if (p < ne) {
      et(p, nt) = gradient_[i];
    } else {
      bt[p - ne] = gradient_[i];
    }
  }
  if (ne == 0) {
    marginal->information = tt;
    marginal->gradient = bt;
    return Status::Ok();
  }
  Eigen::SparseMatrix<double> h_ee(ne, ne);
  h_ee.setFromTriplets(ee.begin(), ee.end());
  auto elimination = std::make_unique<Elimination>();
  SparseCholesky& cholmod = elimination->cholmod;
  if (!Factored(cholmod, h_ee)) {
    // A component of E that nothing in the model anchors (e.g. a spatial summary's
    // relative-only part with no kept variable): pin it at x̄ with a tiny diagonal.
    for (int i = 0; i < ne; ++i) h_ee.coeffRef(i, i) += 1e-12 * largest_diagonal + 1e-300;
    if (!Factored(cholmod, h_ee)) {
      return Status::Error("core: the eliminated block is not positive definite");
    }
  }
  // [H_ET | b_E]ᵀ H_EE⁻¹ [H_ET | b_E]: the update of both Λ and g.
  const Eigen::MatrixXd update = SchurUpdate(cholmod, et);
  Eigen::MatrixXd information = tt - update.topLeftCorner(nt, nt);
  marginal->information = 0.5 * (information + information.transpose());
  marginal->gradient = bt - update.col(nt).head(nt);
  elimination->position = std::move(position);
  elimination->kept = marginal->keys;
  elimination->h_et = et.leftCols(nt);
  elimination->b_e = et.col(nt);
  elimination_ = std::move(elimination);
  return Status::Ok();
}

std::vector<int> CondensedCore::TangentIndices(const std::vector<Key>& keys) const {
  std::vector<int> indices;
  for (const Key key : keys) {
    const int offset = offset_.at(key);
    for (int i = 0; i < TangentSize(all_.at(key)); ++i) indices.push_back(offset + i);
  }
  return indices;
}

bool CondensedCore::FactorHybrid(const std::vector<Key>& last, Covariance* covariance) {
  covariance->hybrid = false;
  covariance->trailing.clear();
  if (hessian_has_priors_) return false;  // the priors' part is no longer apart
  // D: the priors' free variables (prior_keys_, in its order) but `last`, then `last`;
  // S: the rest.
  std::unordered_set<Key> in_d;
  std::vector<Key> d_keys;
  std::unordered_set<Key> trailing(last.begin(), last.end());
  for (const Key key : prior_keys_) {
    if (trailing.count(key) == 0 && in_d.insert(key).second) d_keys.push_back(key);
  }
  for (const Key key : last) {
    if (offset_.count(key) > 0 && in_d.insert(key).second) {
      d_keys.push_back(key);
      covariance->trailing.push_back(key);
    }
  }
  const int n = static_cast<int>(gradient_.size());
  int nd = 0;
  for (const Key key : d_keys) nd += TangentSize(all_.at(key));
  const int ns = n - nd;
  if (nd == 0 || ns == 0) return false;
  // S's variables by connected component (union-find over the factors' pattern), each
  // component contiguous, in the order their first variables come in keys_.
  std::vector<Key> s_keys;
  std::vector<int> variable_of(n, -1);  // core tangent index -> index in s_keys
  for (const Key key : keys_) {
    if (in_d.count(key) > 0) continue;
    for (int i = 0; i < TangentSize(all_.at(key)); ++i) {
      variable_of[offset_.at(key) + i] = static_cast<int>(s_keys.size());
    }
    s_keys.push_back(key);
  }
  std::vector<int> parent(s_keys.size());
  for (size_t i = 0; i < parent.size(); ++i) parent[i] = static_cast<int>(i);
  auto root = [&parent](int i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (int col = 0; col < hessian_.outerSize(); ++col) {
    if (variable_of[col] < 0) continue;
    for (Eigen::SparseMatrix<double>::InnerIterator it(hessian_, col); it; ++it) {
      if (variable_of[it.row()] >= 0) parent[root(variable_of[it.row()])] = root(variable_of[col]);
    }
  }
  std::vector<std::vector<Key>> components;
  std::unordered_map<int, int> component_of_root;
  for (size_t i = 0; i < s_keys.size(); ++i) {
    const auto [it, added] =
        component_of_root.emplace(root(static_cast<int>(i)), static_cast<int>(components.size()));
    if (added) components.emplace_back();
    components[it->second].push_back(s_keys[i]);
  }
  // An SE(3) component in an AMD order of its block graph (BlockSparseCholesky
  // factors as stored); CHOLMOD orders its own.
  const bool poses3 = std::all_of(s_keys.begin(), s_keys.end(), [this](Key key) {
    return all_.at(key) == VariableType::kPose3;
  });
  if (poses3) {
    std::unordered_map<Key, int> index_of;
    std::vector<int> component_of(s_keys.size()), local(s_keys.size());
    for (size_t c = 0; c < components.size(); ++c) {
      for (size_t i = 0; i < components[c].size(); ++i) {
        index_of[components[c][i]] = static_cast<int>(i);
      }
    }
    for (size_t i = 0; i < s_keys.size(); ++i) {
      const int c = component_of_root.at(root(static_cast<int>(i)));
      component_of[i] = c;
      local[i] = index_of.at(s_keys[i]);
    }
    std::vector<std::vector<std::vector<int>>> above(components.size());  // upper pattern
    for (size_t c = 0; c < components.size(); ++c) above[c].resize(components[c].size());
    for (int col = 0; col < hessian_.outerSize(); ++col) {
      const int vc = variable_of[col];
      if (vc < 0) continue;
      for (Eigen::SparseMatrix<double>::InnerIterator it(hessian_, col); it; ++it) {
        const int vr = variable_of[it.row()];
        if (vr < 0 || local[vr] >= local[vc]) continue;
        above[component_of[vc]][local[vc]].push_back(local[vr]);
      }
    }
    SparseCholesky ordering;
    for (size_t c = 0; c < components.size(); ++c) {
      const int count = static_cast<int>(components[c].size());
      if (count < 3) continue;
      std::vector<int> starts = {0}, rows;
      for (std::vector<int>& column : above[c]) {
        std::sort(column.begin(), column.end());
        column.erase(std::unique(column.begin(), column.end()), column.end());
        rows.insert(rows.end(), column.begin(), column.end());
        starts.push_back(static_cast<int>(rows.size()));
      }
      if (rows.empty()) continue;
      std::vector<int> permutation(count);
      if (!ordering.AmdOrdering(count, starts.data(), rows.data(), permutation.data())) continue;
      std::vector<Key> ordered(count);
      for (int k = 0; k < count; ++k) ordered[k] = components[c][permutation[k]];
      components[c] = std::move(ordered);
    }
  }
  std::vector<int>& position = covariance->position;
  position.assign(n, -1);
  covariance->block_start.assign(1, 0);
  int s = 0, d = ns;
  for (const std::vector<Key>& component : components) {
    for (const Key key : component) {
      for (int i = 0; i < TangentSize(all_.at(key)); ++i) position[offset_.at(key) + i] = s++;
    }
    covariance->block_start.push_back(s);
  }
  for (const Key key : d_keys) {
    for (int i = 0; i < TangentSize(all_.at(key)); ++i) position[offset_.at(key) + i] = d++;
  }
  // The factors' part, then the priors' (all in D) copied by runs of variables that
  // are consecutive both in prior_block_ and in D (D lists them in prior_keys_' order,
  // only the trailing ones move).
  const int block_count = static_cast<int>(covariance->block_start.size()) - 1;
  std::vector<int> block_of(ns);
  for (int b = 0; b < block_count; ++b) {
    std::fill(block_of.begin() + covariance->block_start[b],
              block_of.begin() + covariance->block_start[b + 1], b);
  }
  std::vector<std::vector<Eigen::Triplet<double>>> ss(block_count);  // in block coordinates
  std::vector<Eigen::Triplet<double>> sd;
  Eigen::MatrixXd& h_dd = covariance->factor;
  h_dd.setZero(nd, nd);
  for (int col = 0; col < hessian_.outerSize(); ++col) {
    const int c = position[col];
    for (Eigen::SparseMatrix<double>::InnerIterator it(hessian_, col); it; ++it) {
      const int r = position[it.row()];
      if (r < ns && c < ns) {
        const int start = covariance->block_start[block_of[c]];
        if (r <= c) ss[block_of[c]].emplace_back(r - start, c - start, it.value());
      } else if (r < ns) {
        sd.emplace_back(r, c - ns, it.value());
      } else if (c >= ns) {
        h_dd(r - ns, c - ns) += it.value();
      }
    }
  }
  struct Run {
    int prior = 0, d = 0, size = 0;
  };
  std::vector<Run> runs;
  for (const Key key : prior_keys_) {
    const int p = prior_offset_.at(key), d = position[offset_.at(key)] - ns;
    const int size = TangentSize(all_.at(key));
    if (!runs.empty() && runs.back().prior + runs.back().size == p &&
        runs.back().d + runs.back().size == d) {
      runs.back().size += size;
    } else {
      runs.push_back({p, d, size});
    }
  }
  for (const Run& c : runs) {
    for (const Run& r : runs) {
      h_dd.block(r.d, c.d, r.size, c.size) +=
          prior_block_.block(r.prior, c.prior, r.size, c.size);
    }
  }
  covariance->h_sd.resize(ns, nd);
  covariance->h_sd.setFromTriplets(sd.begin(), sd.end());
  // Each block factored (a relinearized core has the same blocks: their analyses are
  // kept), and its part of the update H_DS H_SS⁻¹ H_SD formed on the columns of D it
  // touches only: G_b = H_{S_b,D_b}, update G_bᵀ H_bb⁻¹ G_b.
  if (static_cast<int>(covariance->blocks.size()) != block_count) {
    covariance->blocks.clear();
    covariance->pose_blocks.clear();
    for (int b = 0; b < block_count; ++b) {
      covariance->blocks.push_back(std::make_unique<SparseCholesky>());
      covariance->pose_blocks.push_back(std::make_unique<BlockSparseCholesky>());
    }
  }
  covariance->blocked.assign(block_count, 0);
  for (int b = 0; b < block_count; ++b) {
    const int size = covariance->block_start[b + 1] - covariance->block_start[b];
    Eigen::SparseMatrix<double> block(size, size);
    if (poses3) {
      // Whole 6 x 6 blocks (the diagonal ones' upper triangles), zeros kept.
      std::map<std::pair<int, int>, Eigen::Matrix<double, 6, 6>> whole;
      for (const Eigen::Triplet<double>& t : ss[b]) {
        auto [it, added] = whole.try_emplace({t.row() / 6, t.col() / 6});
        if (added) it->second.setZero();
        it->second(t.row() % 6, t.col() % 6) = t.value();
      }
      std::vector<Eigen::Triplet<double>> entries;
      for (const auto& [at, values] : whole) {
        for (int c = 0; c < 6; ++c) {
          for (int r = 0; r < (at.first == at.second ? c + 1 : 6); ++r) {
            entries.emplace_back(6 * at.first + r, 6 * at.second + c, values(r, c));
          }
        }
      }
      block.setFromTriplets(entries.begin(), entries.end());
      // (The analysis is kept while the pattern is the same: a relinearized core's.)
      BlockSparseCholesky& factor = *covariance->pose_blocks[b];
      if (factor.Analyze(block, size, 6)) {
        if (!factor.Factor(block, block.valuePtr())) return false;
        covariance->blocked[b] = 1;
        continue;
      }
    } else {
      block.setFromTriplets(ss[b].begin(), ss[b].end());
    }
    if (!Factored(*covariance->blocks[b], block)) return false;
  }
  std::vector<std::vector<int>> columns_of(block_count);  // the D columns each touches
  const Eigen::SparseMatrix<double>& h_sd = covariance->h_sd;
  for (int c = 0; c < nd; ++c) {
    for (Eigen::SparseMatrix<double>::InnerIterator it(h_sd, c); it; ++it) {
      std::vector<int>& columns = columns_of[block_of[it.row()]];
      if (columns.empty() || columns.back() != c) columns.push_back(c);
    }
  }
  for (int b = 0; b < block_count; ++b) {
    const std::vector<int>& columns = columns_of[b];
    if (columns.empty()) continue;
    const int start = covariance->block_start[b], size = covariance->block_start[b + 1] - start;
    // G_b dense (the solve's right-hand side) and sparse (the product with the
    // solution: H_SD has a few entries per column, its dense product was most of a
    // relinearization of sphere2500's cores, bench/RESULTS.md "Right in 3D, fourth round").
    Eigen::MatrixXd g = Eigen::MatrixXd::Zero(size, columns.size());
    std::vector<Eigen::Triplet<double>> entries;
    for (size_t j = 0; j < columns.size(); ++j) {
      for (Eigen::SparseMatrix<double>::InnerIterator it(h_sd, columns[j]); it; ++it) {
        if (block_of[it.row()] != b) continue;
        g(it.row() - start, j) = it.value();
        entries.emplace_back(it.row() - start, static_cast<int>(j), it.value());
      }
    }
    Eigen::SparseMatrix<double> g_sparse(size, static_cast<int>(columns.size()));
    g_sparse.setFromTriplets(entries.begin(), entries.end());
    const Eigen::MatrixXd solved = covariance->SolveBlock(b, g);
    // G_bᵀ X entry by entry: (k, j) is G_b's column k (a few entries) against X's
    // column j.
    const int m = static_cast<int>(g_sparse.cols());
    Eigen::MatrixXd update(m, m);
    for (int j = 0; j < m; ++j) {
      const double* x = solved.col(j).data();
      for (int k = 0; k < m; ++k) {
        double sum = 0.0;
        for (Eigen::SparseMatrix<double>::InnerIterator it(g_sparse, k); it; ++it) {
          sum += it.value() * x[it.row()];
        }
        update(k, j) = sum;
      }
    }
    for (size_t j = 0; j < columns.size(); ++j) {
      for (size_t i = 0; i < columns.size(); ++i) h_dd(columns[i], columns[j]) -= update(i, j);
    }
  }
  // Every term above is symmetric and complete in the lower triangle, all the LLT reads.
  if (!FactorDenseTimed(covariance)) return false;
  covariance->hybrid = true;
  covariance->s_size = ns;
  return true;
}

bool CondensedCore::FactorDenseTimed(Covariance* covariance) {
  const ScopedTimer timer(&dense_factorization_time_s_);
  return covariance->FactorDense();
}

Status CondensedCore::Factorize(const std::vector<Key>& last) {
  // A sparse model factorized again (Relinearize) keeps its CHOLMOD analysis.
  std::unique_ptr<Covariance> covariance = std::move(covariance_);
  if (!covariance || covariance->dense || dense_) covariance = std::make_unique<Covariance>();
  covariance->mean.resize(0);
  kept_ = LinearizedMarginal();
  kept_mean_.resize(0);
  if (gradient_.size() == 0) return Status::Error("core: no free variables");
  if (dense_) {
    covariance->dense = true;
    const int n = static_cast<int>(gradient_.size());
    std::unordered_set<Key> trailing;
    for (const Key key : last) {
      if (all_.count(key) == 0 || offset_.count(key) == 0) continue;
      if (trailing.insert(key).second) covariance->trailing.push_back(key);
    }
    std::vector<int>& position = covariance->position;
    position.assign(n, -1);
    int p = 0;
    for (const Key key : keys_) {
      if (trailing.count(key) > 0) continue;
      for (int i = 0; i < TangentSize(all_.at(key)); ++i) position[offset_.at(key) + i] = p++;
    }
    for (const Key key : covariance->trailing) {
      for (int i = 0; i < TangentSize(all_.at(key)); ++i) position[offset_.at(key) + i] = p++;
    }
    Eigen::MatrixXd& permuted = covariance->factor;
    permuted.resize(n, n);
    for (int c = 0; c < n; ++c) {
      for (int r = 0; r < n; ++r) permuted(position[r], position[c]) = dense_hessian_(r, c);
    }
    if (!FactorDenseTimed(covariance.get())) {
      hessian_ = dense_hessian_.sparseView();  // for the elimination (Marginal)
      return Status::Error("core: the model is not positive definite");
    }
  } else if (!FactorHybrid(last, covariance.get())) {
    // CHOLMOD factors all of H instead.
    covariance->factor = Eigen::MatrixXd();
    AddPriorsToHessian();
    Eigen::SparseMatrix<double> upper = hessian_.triangularView<Eigen::Upper>();
    if (!Factored(covariance->cholmod, upper)) {
      return Status::Error("core: the model is not positive definite");
    }
  }
  if (!covariance->SetMean(gradient_)) {
    return Status::Error("core: the model's mean is not finite");
  }
  covariance_ = std::move(covariance);
  // CondenseOnto and Relinearize need only the factor; Build makes the Hessian again.
  hessian_ = Eigen::SparseMatrix<double>();
  dense_hessian_ = Eigen::MatrixXd();
  return Status::Ok();
}

Status CondensedCore::CondenseOnto(const std::vector<Key>& keys) {
  std::vector<Key> added;
  std::unordered_set<Key> kept(kept_.keys.begin(), kept_.keys.end());
  for (const Key key : keys) {
    if (all_.count(key) == 0) {
      return Status::Error("core: kept variable " + std::to_string(key) + " not in the core");
    }
    if (offset_.count(key) == 0 || !kept.insert(key).second) continue;  // constant/kept
    added.push_back(key);
  }
  if (added.empty()) return Status::Ok();
  if (!covariance_) {
    std::vector<Key> all = kept_.keys;
    all.insert(all.end(), added.begin(), added.end());
    LinearizedMarginal marginal;
    const Status status = Marginal(all, &marginal);
    if (status.ok()) kept_ = std::move(marginal);
    return status;
  }
  const std::vector<int> old_index = TangentIndices(kept_.keys);
  const std::vector<int> new_index = TangentIndices(added);
  const int nt = static_cast<int>(old_index.size());
  const int k = static_cast<int>(new_index.size());
  if (nt == 0 && (covariance_->dense || covariance_->hybrid) &&
      added == covariance_->trailing) {
    // T is the factor's trailing block: Λ_T = L_TT L_TTᵀ (the Schur complement).
    kept_.information = TrailingFactorProduct(covariance_->factor.bottomRightCorner(k, k));
    kept_mean_.resize(k);
    for (int j = 0; j < k; ++j) kept_mean_[j] = covariance_->mean[new_index[j]];
    kept_.gradient = -kept_.information * kept_mean_;
    AppendKept(added);
    return Status::Ok();
  }
  // Σ_{TJ,J}: the rows of T and of the added variables J of H⁻¹ E_J (their covariance
  // columns).
  Eigen::MatrixXd unit = Eigen::MatrixXd::Zero(gradient_.size(), k);
  for (int j = 0; j < k; ++j) unit(new_index[j], j) = 1.0;
  std::vector<int> rows = old_index;
  rows.insert(rows.end(), new_index.begin(), new_index.end());
  const Eigen::MatrixXd columns = covariance_->SolveRows(unit, &rows);  // T, then J
  const Eigen::MatrixXd s = columns.topRows(nt), sigma = columns.bottomRows(k);
  // Λ' = [Σ_TT Σ_TJ; Σ_JT Σ_JJ]⁻¹ by the block inverse: with U = Λ Σ_TJ and the
  // conditional covariance S = Σ_JJ − Σ_JTΛΣ_TJ of J given T,
  //   Λ' = [Λ + U S⁻¹ Uᵀ, −U S⁻¹; −S⁻¹ Uᵀ, S⁻¹].
  const Eigen::MatrixXd u = kept_.information * s;
  Eigen::MatrixXd conditional = sigma - s.transpose() * u;
  conditional = 0.5 * (conditional + conditional.transpose()).eval();
  const Eigen::LLT<Eigen::MatrixXd> llt(conditional);
  if (llt.info() != Eigen::Success) {
    return Status::Error("core: a kept variable's conditional covariance is not positive definite");
  }
  const Eigen::MatrixXd s_inverse = llt.solve(Eigen::MatrixXd::Identity(k, k));
  const Eigen::MatrixXd us = u * s_inverse;
  Eigen::MatrixXd information(nt + k, nt + k);
  information.topLeftCorner(nt, nt) = kept_.information + us * u.transpose();
  information.topRightCorner(nt, k) = -us;
  information.bottomLeftCorner(k, nt) = -us.transpose();
  information.bottomRightCorner(k, k) = s_inverse;
  kept_.information = 0.5 * (information + information.transpose());
  kept_mean_.conservativeResize(nt + k);
  for (int j = 0; j < k; ++j) kept_mean_[nt + j] = covariance_->mean[new_index[j]];
  // The marginal's minimizer is μ_T: Λ'μ_T + g = 0.
  kept_.gradient = -kept_.information * kept_mean_;
  AppendKept(added);
  return Status::Ok();
}

void CondensedCore::AppendKept(const std::vector<Key>& added) {
  int ambient = static_cast<int>(kept_.linearization_point.size());
  for (const Key key : added) {
    kept_.keys.push_back(key);
    kept_.types.push_back(all_.at(key));
    const Eigen::VectorXd& value = point_.at(key);
    kept_.linearization_point.conservativeResize(ambient + value.size());
    kept_.linearization_point.segment(ambient, value.size()) = value;
    ambient += static_cast<int>(value.size());
  }
}

void CondensedCore::MoveToConditionalMean(GraphProblem* problem) const {
  if (covariance_) {
    // The conditional mean given ε_T = δ_T: ε = μ + H⁻¹ P_T Λ (δ_T − μ_T)
    // (Σ_{:,T} Σ_TT⁻¹ (δ_T − μ_T) with one solve).
    const std::vector<int> index = TangentIndices(kept_.keys);
    Eigen::VectorXd dt(index.size());
    int t = 0;
    for (const Key key : kept_.keys) {
      const VariableType type = all_.at(key);
      MinusWithJacobian(type, problem->Value(key).data(), point_.at(key).data(),
                        dt.data() + t, nullptr);
      t += TangentSize(type);
    }
    const Eigen::VectorXd z = kept_.information * (dt - kept_mean_);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(gradient_.size(), 1);
    for (size_t i = 0; i < index.size(); ++i) rhs(index[i], 0) = z[i];
    const Eigen::VectorXd de = covariance_->mean + covariance_->Solve(rhs);
    std::unordered_set<Key> kept(kept_.keys.begin(), kept_.keys.end());
    for (const Key key : keys_) {
      if (kept.count(key) > 0) continue;
      const VariableType type = all_.at(key);
      Eigen::VectorXd value(AmbientSize(type));
      ManifoldPlus(type, point_.at(key).data(), de.data() + offset_.at(key), value.data());
      problem->SetValue(key, value);
    }
  } else if (elimination_) {
    Elimination& e = *elimination_;
    // δ_T at the current values, then δ_E = −H_EE⁻¹ (b_E + H_ET δ_T).
    Eigen::VectorXd dt(e.h_et.cols());
    int t = 0;
    for (const Key key : e.kept) {
      const VariableType type = all_.at(key);
      MinusWithJacobian(type, problem->Value(key).data(), point_.at(key).data(),
                        dt.data() + t, nullptr);
      t += TangentSize(type);
    }
    Eigen::MatrixXd rhs = -(e.b_e + e.h_et * dt);
    const Eigen::VectorXd de = e.cholmod.Solve(rhs);
    std::unordered_set<Key> kept(e.kept.begin(), e.kept.end());
    for (const Key key : keys_) {
      if (kept.count(key) > 0) continue;
      const VariableType type = all_.at(key);
      Eigen::VectorXd delta(TangentSize(type));
      for (int i = 0; i < delta.size(); ++i) delta[i] = de[e.position[offset_.at(key) + i]];
      Eigen::VectorXd value(AmbientSize(type));
      ManifoldPlus(type, point_.at(key).data(), delta.data(), value.data());
      problem->SetValue(key, value);
    }
  }
}

bool CondensedCore::ShiftPriors(const GraphProblem& problem, bool keep_curvature) {
  if (original_priors_.empty()) {
    for (LinearizedMarginal& prior : priors_) {
      Eigen::VectorXd delta(prior.TangentDimension());
      int a = 0, t = 0;
      for (size_t i = 0; i < prior.keys.size(); ++i) {
        const VariableType type = prior.types[i];
        const Eigen::VectorXd& value = problem.Value(prior.keys[i]);
        MinusWithJacobian(type, value.data(), prior.linearization_point.data() + a,
                          delta.data() + t, nullptr);
        prior.linearization_point.segment(a, AmbientSize(type)) = value;
        a += AmbientSize(type);
        t += TangentSize(type);
      }
      prior.gradient += prior.information * delta;
    }
    return false;
  }
  CHECK_EQ(original_priors_.size(), priors_.size());
  for (size_t k = 0; k < priors_.size(); ++k) {
    const LinearizedMarginal& original = original_priors_[k];
    LinearizedMarginal& prior = priors_[k];
    const int n = original.TangentDimension();
    Eigen::VectorXd delta(n);
    std::vector<Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>> j(
        original.keys.size());
    std::vector<int> offsets(original.keys.size());
    for (size_t i = 0, a = 0, t = 0; i < original.keys.size(); ++i) {
      const VariableType type = original.types[i];
      const Eigen::VectorXd& value = problem.Value(original.keys[i]);
      j[i].resize(TangentSize(type), TangentSize(type));
      MinusWithTangentJacobian(type, value.data(), original.linearization_point.data() + a,
                               delta.data() + t, j[i].data());
      prior.linearization_point.segment(a, AmbientSize(type)) = value;
      offsets[i] = static_cast<int>(t);
      a += AmbientSize(type);
      t += TangentSize(type);
    }
    const Eigen::VectorXd pull = original.information * delta + original.gradient;
    for (size_t i = 0; i < j.size(); ++i) {
      prior.gradient.segment(offsets[i], j[i].rows()) =
          j[i].transpose() * pull.segment(offsets[i], j[i].rows());
    }
    if (keep_curvature) continue;
    if (std::all_of(original.types.begin(), original.types.end(),
                    [](VariableType type) { return type == VariableType::kPose3; })) {
      // Every block 6 x 6: Λ'_rc = J_rᵀ Λ_rc J_c per pair in fixed-size products, one
      // pass over Λ. Why: the two n x n passes below (column-major rows strided) were
      // 10-34 ms of an SE(3) relinearization on grid3d's 1,800-dimensional summary
      // prior (bench/RESULTS.md, "Right in 3D, seventh round").
      using Block = Eigen::Matrix<double, 6, 6>;
      using RowBlock = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
      const int blocks = static_cast<int>(j.size());
      for (int c = 0; c < blocks; ++c) {
        const Eigen::Map<const RowBlock> jc(j[c].data());
        for (int r = 0; r < blocks; ++r) {
          const Eigen::Map<const RowBlock> jr(j[r].data());
          const Block lambda_jc = original.information.block<6, 6>(6 * r, 6 * c) * jc;
          prior.information.block<6, 6>(6 * r, 6 * c).noalias() = jr.transpose() * lambda_jc;
        }
      }
      continue;
    }
    // Λ' = JᵀΛJ by blocks: columns scaled by J, then rows by Jᵀ.
    Eigen::MatrixXd lambda_j(n, n);
    for (size_t c = 0; c < j.size(); ++c) {
      lambda_j.middleCols(offsets[c], j[c].cols()).noalias() =
          original.information.middleCols(offsets[c], j[c].rows()) * j[c];
    }
    for (size_t r = 0; r < j.size(); ++r) {
      prior.information.middleRows(offsets[r], j[r].cols()).noalias() =
          j[r].transpose() * lambda_j.middleRows(offsets[r], j[r].rows());
    }
  }
  return !keep_curvature;
}

Status CondensedCore::Relinearize(GraphProblem* problem) {
  if (keys_.empty()) return Status::Error("core: empty");
  const bool factorized = covariance_ != nullptr;
  const std::vector<Key> kept_keys = kept_.keys;
  MoveToConditionalMean(problem);
  // The priors at the new point (moved out: BuildModel takes them back); their
  // curvature block is reused unless it changed.
  const bool curvature_changed = ShiftPriors(*problem, /*keep_curvature=*/false);
  std::vector<LinearizedMarginal> shifted = std::move(priors_);
  std::vector<LinearizedMarginal> originals = std::move(original_priors_);
  // BuildModel clears the model; the factorization goes back for Factorize to reuse.
  std::unique_ptr<Covariance> previous = std::move(covariance_);
  Status status = BuildModel(*problem, std::move(variables_), std::move(factors_),
                             std::move(shifted),
                             curvature_changed ? Eigen::MatrixXd() : std::move(prior_block_));
  original_priors_ = std::move(originals);
  if (!status.ok() || !factorized) return status;
  covariance_ = std::move(previous);
  status = Factorize(kept_keys);
  if (!status.ok()) return status;
  status = CondenseOnto(kept_keys);
  return status;
}

Status CondensedCore::Recenter(GraphProblem* problem) {
  if (!covariance_ || jacobians_.size() != factors_.size()) {
    return Status::Error("core: recentering needs a factorized model and its Jacobians");
  }
  MoveToConditionalMean(problem);
  ShiftPriors(*problem, /*keep_curvature=*/true);
  for (const Key key : keys_) point_[key] = problem->Value(key);
  // b = J̄ᵀr: the residuals at the new point through the Jacobians at the old one.
  gradient_.setZero();
  const Status status = AddFactorGradients(*problem, factors_, jacobians_, &gradient_);
  if (!status.ok()) return Status::Error("core: " + status.message());
  AddPriorGradients();
  // The same H (and factor, and Λ_T) with the new b: μ = −H⁻¹b, and the marginal's
  // linear term from its minimizer μ_T as in CondenseOnto.
  if (!covariance_->SetMean(gradient_)) {
    return Status::Error("core: the model's mean is not finite");
  }
  const std::vector<int> index = TangentIndices(kept_.keys);
  for (size_t i = 0; i < index.size(); ++i) kept_mean_[i] = covariance_->mean[index[i]];
  kept_.gradient = -kept_.information * kept_mean_;
  for (size_t i = 0, a = 0; i < kept_.keys.size(); ++i) {
    const Eigen::VectorXd& value = point_.at(kept_.keys[i]);
    kept_.linearization_point.segment(a, value.size()) = value;
    a += value.size();
  }
  recentered_ = true;
  return Status::Ok();
}

std::int64_t CondensedCore::Bytes() const {
  std::int64_t bytes = static_cast<std::int64_t>(hessian_.nonZeros()) *
                           static_cast<std::int64_t>(sizeof(double) + sizeof(int)) +
                       static_cast<std::int64_t>(hessian_.outerSize() + 1) * sizeof(int) +
                       gradient_.size() * static_cast<std::int64_t>(sizeof(double)) +
                       static_cast<std::int64_t>(dense_hessian_.size()) * sizeof(double) +
                       static_cast<std::int64_t>(prior_block_.size()) * sizeof(double);
  for (const auto& [key, value] : point_) bytes += value.size() * sizeof(double);
  for (const FactorLinearizer::Blocks& blocks : jacobians_) {
    for (const auto& [row, j] : blocks) {
      bytes += j.size() * static_cast<std::int64_t>(sizeof(double)) + sizeof(int);
    }
  }
  for (const auto* priors : {&priors_, &original_priors_}) {
    for (const LinearizedMarginal& prior : *priors) {
      bytes += (prior.information.size() + prior.gradient.size() +
                prior.linearization_point.size()) *
               static_cast<std::int64_t>(sizeof(double));
    }
  }
  if (elimination_) {
    bytes += (elimination_->h_et.size() + elimination_->b_e.size()) *
                 static_cast<std::int64_t>(sizeof(double)) +
             elimination_->cholmod.Bytes();
  }
  if (covariance_) {
    bytes += covariance_->Bytes() +
             covariance_->mean.size() * static_cast<std::int64_t>(sizeof(double));
  }
  bytes += (kept_.information.size() + kept_.gradient.size() +
            kept_.linearization_point.size() + kept_mean_.size()) *
           static_cast<std::int64_t>(sizeof(double));
  return bytes;
}

}  // namespace csslam
