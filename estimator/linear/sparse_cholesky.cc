#include "estimator/linear/sparse_cholesky.h"

#include <algorithm>
#include <vector>

#include <glog/logging.h>
#include <suitesparse/cholmod.h>

#include "estimator/linear/blas_threads.h"
#include "estimator/linear/cholmod_views.h"

namespace csslam {

struct SparseCholesky::Impl {
  Impl() {
    UseCallerThreadForBlas();  // CHOLMOD's supernodal factors call BLAS
    cholmod_start(&common);
  }
  ~Impl() {
    if (factor != nullptr) cholmod_free_factor(&factor, &common);
    if (solution != nullptr) cholmod_free_dense(&solution, &common);
    if (solve_y != nullptr) cholmod_free_dense(&solve_y, &common);
    if (solve_e != nullptr) cholmod_free_dense(&solve_e, &common);
    cholmod_finish(&common);
  }
  cholmod_sparse View(const Matrix& matrix) const {
    cholmod_sparse view = CholmodViewOfUpper(*matrix.upper);
    if (matrix.size >= 0) {
      view.nrow = view.ncol = matrix.size;
      view.nzmax = matrix.upper->outerIndexPtr()[matrix.size];
    }
    if (matrix.values != nullptr) view.x = const_cast<double*>(matrix.values);
    return view;
  }

  cholmod_common common;
  cholmod_factor* factor = nullptr;
  AnalyzedPattern analyzed;  // the pattern `factor` was analyzed for
  std::vector<int> permutation;  // ... and the permutation, with kGiven
  bool analyzed_supernodal = false;  // ... and whether supernodal
  // cholmod_solve2's result and workspace, reused from solve to solve.
  cholmod_dense* solution = nullptr;
  cholmod_dense* solve_y = nullptr;
  cholmod_dense* solve_e = nullptr;
};

SparseCholesky::SparseCholesky(const SparseCholeskyOptions& options)
    : options_(options), impl_(std::make_unique<Impl>()) {
  cholmod_common& common = impl_->common;
  common.print = 0;  // failures are reported through the results
  using Ordering = SparseCholeskyOptions::Ordering;
  if (options.ordering != Ordering::kAutomatic) {
    common.nmethods = 1;
    common.method[0].ordering = options.ordering == Ordering::kAmd       ? CHOLMOD_AMD
                                : options.ordering == Ordering::kNatural ? CHOLMOD_NATURAL
                                                                         : CHOLMOD_GIVEN;
  }
  common.postorder = options.postorder;
  CHECK(!(options.simplicial && options.supernodal_if_dense))
      << "simplicial and supernodal_if_dense exclude each other";
  if (options.simplicial) common.supernodal = CHOLMOD_SIMPLICIAL;
  common.final_ll = options.final_ll;
  if (options.supernodal_if_dense) {
    common.supernodal = CHOLMOD_AUTO;
    common.final_asis = false;  // then convert, as the final_* below say
    common.final_super = false;
    common.final_ll = true;
    common.final_pack = true;
    common.final_monotonic = true;
  }
}

SparseCholesky::~SparseCholesky() = default;

bool SparseCholesky::Analyze(const Matrix& matrix, const int* permutation) {
  CHECK(matrix.upper != nullptr);
  const bool given = options_.ordering == SparseCholeskyOptions::Ordering::kGiven;
  CHECK_EQ(given, permutation != nullptr) << "a permutation goes with kGiven only";
  cholmod_sparse view = impl_->View(matrix);
  const int n = static_cast<int>(view.ncol);
  // (A supernodal factor, once converted to columns, has lost its analysis.)
  if (impl_->factor != nullptr && impl_->analyzed.Matches(view) &&
      static_cast<bool>(impl_->factor->is_super) == impl_->analyzed_supernodal &&
      (!given || std::equal(permutation, permutation + n, impl_->permutation.begin(),
                            impl_->permutation.end()))) {
    return true;
  }
  if (impl_->factor != nullptr) cholmod_free_factor(&impl_->factor, &impl_->common);
  ++analyses_;
  impl_->factor = given ? cholmod_analyze_p(&view, const_cast<int*>(permutation), nullptr, 0,
                                            &impl_->common)
                        : cholmod_analyze(&view, &impl_->common);
  if (impl_->factor == nullptr) return false;
  impl_->analyzed_supernodal = impl_->factor->is_super;
  impl_->analyzed.Remember(view);
  if (given) impl_->permutation.assign(permutation, permutation + n);
  return true;
}

SparseCholesky::Outcome SparseCholesky::Factor(const Matrix& matrix) {
  if (impl_->factor == nullptr) return Outcome::kFailed;
  cholmod_sparse view = impl_->View(matrix);
  cholmod_factorize(&view, impl_->factor, &impl_->common);
  const int status = impl_->common.status;
  if (status == CHOLMOD_NOT_POSDEF) return Outcome::kNotPositiveDefinite;
  if (status != CHOLMOD_OK) return Outcome::kFailed;
  return static_cast<int>(impl_->factor->minor) == static_cast<int>(view.ncol)
             ? Outcome::kOk
             : Outcome::kNotPositiveDefinite;
}

SparseCholesky::Outcome SparseCholesky::AnalyzeAndFactor(const Matrix& matrix,
                                                         const int* permutation) {
  if (!Analyze(matrix, permutation)) return Outcome::kFailed;
  return Factor(matrix);
}

void SparseCholesky::Solve(const Eigen::MatrixXd& rhs, Eigen::MatrixXd* solution) {
  CHECK(impl_->factor != nullptr) << "Solve before Factor";
  cholmod_dense b = CholmodViewOf(const_cast<Eigen::MatrixXd&>(rhs));  // read only
  CHECK(cholmod_solve2(CHOLMOD_A, impl_->factor, &b, nullptr, &impl_->solution, nullptr,
                       &impl_->solve_y, &impl_->solve_e, &impl_->common))
      << "CHOLMOD solve failed";
  *solution = Eigen::Map<const Eigen::MatrixXd>(static_cast<const double*>(impl_->solution->x),
                                                rhs.rows(), rhs.cols());
}

int SparseCholesky::failed_column() const {
  return impl_->factor == nullptr ? 0 : static_cast<int>(impl_->factor->minor);
}

namespace {

// The symmetric pattern (upper triangle, sorted columns) of an ordering's input as
// CHOLMOD reads it, over the caller's arrays.
cholmod_sparse PatternView(int n, const int* column_starts, const int* rows) {
  cholmod_sparse graph{};
  graph.nrow = graph.ncol = n;
  graph.nzmax = column_starts[n];
  graph.p = const_cast<int*>(column_starts);
  graph.i = const_cast<int*>(rows);
  graph.stype = 1;
  graph.itype = CHOLMOD_INT;
  graph.xtype = CHOLMOD_PATTERN;
  graph.dtype = CHOLMOD_DOUBLE;
  graph.sorted = 1;
  graph.packed = 1;
  return graph;
}

}  // namespace

bool SparseCholesky::AmdOrdering(int n, const int* column_starts, const int* rows,
                                 int* permutation) {
  cholmod_sparse graph = PatternView(n, column_starts, rows);
  return cholmod_amd(&graph, nullptr, 0, permutation, &impl_->common) != 0;
}

bool SparseCholesky::ConstrainedAmdOrdering(int n, const int* column_starts, const int* rows,
                                            const int* constraints, int* permutation) {
  cholmod_sparse graph = PatternView(n, column_starts, rows);
  return cholmod_camd(&graph, nullptr, 0, const_cast<int*>(constraints), permutation,
                      &impl_->common) != 0;
}

SparseCholesky::Columns SparseCholesky::LowerColumns() const {
  const cholmod_factor* factor = impl_->factor;
  CHECK(factor != nullptr && !factor->is_super && factor->is_ll)
      << "LowerColumns needs a simplicial LLᵀ factor (final_ll)";
  return {static_cast<const int*>(factor->p), static_cast<const int*>(factor->nz),
          static_cast<const int*>(factor->i), static_cast<const double*>(factor->x)};
}

std::int64_t SparseCholesky::Bytes() const {
  const cholmod_factor* factor = impl_->factor;
  if (factor == nullptr) return 0;
  const std::int64_t indices = factor->is_super ? static_cast<std::int64_t>(factor->ssize)
                                                : static_cast<std::int64_t>(factor->nzmax);
  return static_cast<std::int64_t>(factor->xsize) * static_cast<std::int64_t>(sizeof(double)) +
         (indices + 4 * static_cast<std::int64_t>(factor->n)) *
             static_cast<std::int64_t>(sizeof(int));
}

}  // namespace csslam
