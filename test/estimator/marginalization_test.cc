// Marginalization (estimator/marginalization.h) against an independent dense
// reference: tangent Jacobians by central differences through the manifolds'
// Plus, H = JᵀJ, b = Jᵀr, and the Schur complement (and the ((H⁻¹)_BB)⁻¹
// identity) formed densely; the marginal reproducing the batch optimum and the
// full Gauss-Newton step; rank-deficient marginals (history reaching the gauge
// only through the kept variables); error reporting; the PSD check.

#include "estimator/marginalization.h"

#include <ceres/ceres.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "datasets/pose_graph.h"
#include "datasets/synthetic.h"
#include "estimator/batch_solver.h"
#include "estimator/eigenvalue_floor.h"
#include "estimator/graph_problem.h"
#include "estimator/linearized_marginal.h"
#include "factors/pose_manifolds.h"
#include "factors/variable_type.h"
#include "test/matrix_compare.h"

namespace csslam {
namespace {

// ---------------------------------------------------------------------------------
// Helpers.

PoseGraph Manhattan60(std::uint64_t seed = 3, int grid_size = 4) {
  ManhattanOptions options;
  options.poses = 60;
  options.grid_size = grid_size;
  options.seed = seed;
  options.loop_closure_probability = 0.7;
  return GenerateManhattan(options);
}

PoseGraph Grid40(std::uint64_t seed = 5) {
  Grid3dOptions options;
  options.poses = 40;
  options.grid_size = 3;
  options.seed = seed;
  options.loop_closure_probability = 0.8;
  return GenerateGrid3d(options);
}

int NumLoopClosures(const PoseGraph& graph) {
  int n = 0;
  for (const Edge& edge : graph.edges) n += (edge.to - edge.from != 1) ? 1 : 0;
  return n;
}

BatchSolverOptions TightOptions() {
  BatchSolverOptions options;
  options.max_iterations = 1000;
  options.function_tolerance = 1e-16;
  options.gradient_tolerance = 1e-14;
  options.parameter_tolerance = 1e-14;
  return options;
}

// Every vertex of `graph` with `values` (or its own), every edge; `gauge`
// constant.
void BuildProblem(const PoseGraph& graph,
                  const std::map<Key, Eigen::VectorXd>* values, Key gauge,
                  GraphProblem* problem) {
  for (const auto& [key, vertex] : graph.vertices) {
    problem->AddVariable(key, vertex.type,
                         values ? values->at(key) : vertex.value);
  }
  problem->SetConstant(gauge, true);
  for (const Edge& edge : graph.edges) problem->AddEdge(edge);
}

std::map<Key, Eigen::VectorXd> ValuesOf(const GraphProblem& problem) {
  std::map<Key, Eigen::VectorXd> values;
  for (const Key key : problem.Keys()) values[key] = problem.Value(key);
  return values;
}

std::map<Key, Eigen::VectorXd> ValuesOf(const PoseGraph& graph) {
  std::map<Key, Eigen::VectorXd> values;
  for (const auto& [key, vertex] : graph.vertices) values[key] = vertex.value;
  return values;
}

// The optimum of `graph` with `gauge` held at its vertex value.
std::map<Key, Eigen::VectorXd> SolveWithGauge(const PoseGraph& graph,
                                              Key gauge) {
  GraphProblem problem;
  BuildProblem(graph, nullptr, gauge, &problem);
  ceres::Solver::Summary summary;
  problem.Solve(TightOptions().ToCeres(), &summary);
  EXPECT_TRUE(summary.IsSolutionUsable()) << summary.BriefReport();
  return ValuesOf(problem);
}

// Moves every non-constant variable by a random tangent step.
void Perturb(GraphProblem* problem, double sigma_translation,
             double sigma_rotation, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n(0.0, 1.0);
  for (const Key key : problem->Keys()) {
    if (problem->IsConstant(key)) continue;
    const VariableType type = problem->Type(key);
    const int t = TangentSize(type);
    Eigen::VectorXd delta(t);
    const int translation = type == VariableType::kPose2 ? 2 : 3;
    for (int i = 0; i < t; ++i) {
      delta[i] =
          (i < translation ? sigma_translation : sigma_rotation) * n(rng);
    }
    Eigen::VectorXd x = problem->Value(key);
    Eigen::VectorXd y(x.size());
    ManifoldPlus(type, x.data(), delta.data(), y.data());
    problem->SetValue(key, y);
  }
}

// Factors touching any key of `h`, ascending, once each.
std::vector<FactorId> FactorsTouching(const GraphProblem& problem,
                                      const std::vector<Key>& h) {
  std::set<FactorId> ids;
  for (const Key key : h) {
    for (const FactorId id : problem.FactorsOf(key)) ids.insert(id);
  }
  return {ids.begin(), ids.end()};
}

// The variables `factors` touch outside `h`, not constant, ascending.
std::vector<Key> Boundary(const GraphProblem& problem,
                          const std::vector<FactorId>& factors,
                          const std::vector<Key>& h) {
  const std::set<Key> hs(h.begin(), h.end());
  std::set<Key> b;
  for (const FactorId id : factors) {
    for (const Key key : problem.FactorKeys(id)) {
      if (!hs.count(key) && !problem.IsConstant(key)) b.insert(key);
    }
  }
  return {b.begin(), b.end()};
}

// A dense Gauss-Newton system over `order` (tangent blocks in that order),
// Jacobians by central differences of the Ceres cost functions through the
// manifold's Plus. Variables outside `order` (and constant ones) are held
// fixed.
struct DenseSystem {
  std::vector<Key> keys;
  std::vector<int> offsets;
  int dimension = 0;
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd residual;
  Eigen::MatrixXd hessian;   // JᵀJ
  Eigen::VectorXd gradient;  // Jᵀr
  int Offset(Key key) const {
    return offsets[std::find(keys.begin(), keys.end(), key) - keys.begin()];
  }
};

DenseSystem NumericSystem(GraphProblem& problem,
                          const std::vector<FactorId>& factors,
                          const std::vector<Key>& order, double step = 1e-5) {
  DenseSystem s;
  std::map<Key, int> offset_of;
  for (const Key key : order) {
    if (problem.IsConstant(key)) continue;
    s.keys.push_back(key);
    s.offsets.push_back(s.dimension);
    offset_of[key] = s.dimension;
    s.dimension += TangentSize(problem.Type(key));
  }
  int rows = 0;
  for (const FactorId id : factors) {
    rows += problem.problem()
                .GetCostFunctionForResidualBlock(problem.ResidualBlock(id))
                ->num_residuals();
  }
  s.jacobian = Eigen::MatrixXd::Zero(rows, s.dimension);
  s.residual = Eigen::VectorXd::Zero(rows);
  int row = 0;
  for (const FactorId id : factors) {
    const ceres::CostFunction* cost =
        problem.problem().GetCostFunctionForResidualBlock(
            problem.ResidualBlock(id));
    const int m = cost->num_residuals();
    const std::vector<Key>& keys = problem.FactorKeys(id);
    std::vector<Eigen::VectorXd> values;
    for (const Key key : keys) values.push_back(problem.Value(key));
    std::vector<const double*> parameters;
    for (const auto& v : values) parameters.push_back(v.data());
    Eigen::VectorXd r(m);
    EXPECT_TRUE(cost->Evaluate(parameters.data(), r.data(), nullptr));
    s.residual.segment(row, m) = r;
    for (size_t k = 0; k < keys.size(); ++k) {
      const auto it = offset_of.find(keys[k]);
      if (it == offset_of.end()) continue;
      const VariableType type = problem.Type(keys[k]);
      for (int i = 0; i < TangentSize(type); ++i) {
        Eigen::VectorXd delta = Eigen::VectorXd::Zero(TangentSize(type));
        Eigen::VectorXd xp(values[k].size()), xm(values[k].size());
        delta[i] = step;
        ManifoldPlus(type, values[k].data(), delta.data(), xp.data());
        delta[i] = -step;
        ManifoldPlus(type, values[k].data(), delta.data(), xm.data());
        std::vector<const double*> pp = parameters, pm = parameters;
        pp[k] = xp.data();
        pm[k] = xm.data();
        Eigen::VectorXd rp(m), rm(m);
        EXPECT_TRUE(cost->Evaluate(pp.data(), rp.data(), nullptr));
        EXPECT_TRUE(cost->Evaluate(pm.data(), rm.data(), nullptr));
        s.jacobian.block(row, it->second + i, m, 1) = (rp - rm) / (2.0 * step);
      }
    }
    row += m;
  }
  s.hessian = s.jacobian.transpose() * s.jacobian;
  s.gradient = s.jacobian.transpose() * s.residual;
  return s;
}

struct DenseMarginal {
  Eigen::MatrixXd information;  // Schur complement, dense LLT of H_hh
  Eigen::VectorXd gradient;
  Eigen::MatrixXd information_by_inverse;  // ((H⁻¹)_bb)⁻¹, when H is invertible
};

// The Schur complement of the first `eliminated` tangent coordinates of `s`.
DenseMarginal DenseReference(const DenseSystem& s, int eliminated,
                             bool by_inverse) {
  const int ne = eliminated;
  const int nk = s.dimension - ne;
  const Eigen::MatrixXd& h = s.hessian;
  Eigen::LLT<Eigen::MatrixXd> llt(h.topLeftCorner(ne, ne));
  EXPECT_EQ(llt.info(), Eigen::Success);
  DenseMarginal out;
  const Eigen::MatrixXd x = llt.solve(h.topRightCorner(ne, nk));
  out.information =
      h.bottomRightCorner(nk, nk) - h.bottomLeftCorner(nk, ne) * x;
  out.information =
      (0.5 * (out.information + out.information.transpose())).eval();
  out.gradient = s.gradient.tail(nk) -
                 h.bottomLeftCorner(nk, ne) * llt.solve(s.gradient.head(ne));
  if (by_inverse) {
    const Eigen::MatrixXd inverse =
        h.llt().solve(Eigen::MatrixXd::Identity(h.rows(), h.cols()));
    out.information_by_inverse = inverse.bottomRightCorner(nk, nk).llt().solve(
        Eigen::MatrixXd::Identity(nk, nk));
  }
  return out;
}

int TangentDimensionOf(const GraphProblem& problem,
                       const std::vector<Key>& keys) {
  int n = 0;
  for (const Key key : keys) {
    if (!problem.IsConstant(key)) n += TangentSize(problem.Type(key));
  }
  return n;
}

// Checks the header of a marginal: keys, types and linearization point.
void ExpectHeader(const GraphProblem& problem, const std::vector<Key>& keep,
                  const LinearizedMarginal& m) {
  std::vector<Key> expected;
  for (const Key key : keep) {
    if (!problem.IsConstant(key)) expected.push_back(key);
  }
  ASSERT_EQ(m.keys, expected);
  ASSERT_EQ(m.types.size(), m.keys.size());
  int ambient = 0;
  for (size_t i = 0; i < m.keys.size(); ++i) {
    EXPECT_EQ(m.types[i], problem.Type(m.keys[i]));
    EXPECT_EQ(m.Value(static_cast<int>(i)), problem.Value(m.keys[i]));
    ambient += AmbientSize(m.types[i]);
  }
  EXPECT_EQ(m.linearization_point.size(), ambient);
  EXPECT_EQ(m.TangentDimension(), TangentDimensionOf(problem, keep));
  EXPECT_EQ(m.information.rows(), m.TangentDimension());
  EXPECT_EQ(m.information.cols(), m.TangentDimension());
}

// Compares sparse, dense and the numeric reference on one case.
void CheckAgainstReference(GraphProblem& problem,
                           const std::vector<FactorId>& factors,
                           const std::vector<Key>& h, const std::vector<Key>& b,
                           bool full_is_invertible) {
  LinearizedMarginal sparse, dense;
  const Status s1 = MarginalizeSparse(problem, factors, h, b, &sparse);
  ASSERT_TRUE(s1.ok()) << s1.message();
  const Status s2 = MarginalizeDense(problem, factors, h, b, &dense);
  ASSERT_TRUE(s2.ok()) << s2.message();
  ExpectHeader(problem, b, sparse);
  ExpectHeader(problem, b, dense);

  // Sparse == dense (same analytic Jacobians): round-off only.
  EXPECT_LT(RelativeError(sparse.information, dense.information), 1e-9);
  EXPECT_LT(RelativeError(sparse.gradient, dense.gradient), 1e-9);
  EXPECT_LT(RelativeError(sparse.information, sparse.information.transpose()),
            1e-14);

  // Numeric reference over [H, B].
  std::vector<Key> order = h;
  order.insert(order.end(), b.begin(), b.end());
  const DenseSystem system = NumericSystem(problem, factors, order);
  const int ne = TangentDimensionOf(problem, h);
  ASSERT_EQ(system.dimension - ne, sparse.TangentDimension());
  const DenseMarginal ref = DenseReference(system, ne, full_is_invertible);
  // The gradient must matter here (perturbed values).
  ASSERT_GT(ref.gradient.norm(), 1.0);
  const double e_info = RelativeError(sparse.information, ref.information);
  const double e_grad = RelativeError(sparse.gradient, ref.gradient);
  EXPECT_LT(e_info, 1e-8);
  EXPECT_LT(e_grad, 1e-8);
  if (full_is_invertible) {
    const double e_identity =
        RelativeError(ref.information_by_inverse, ref.information);
    ::testing::Test::RecordProperty("identity_error", Format(e_identity));
    EXPECT_LT(e_identity, 1e-9);
    EXPECT_LT(RelativeError(sparse.information, ref.information_by_inverse),
              1e-6);
  }
  EXPECT_TRUE(IsPositiveSemiDefinite(sparse.information, 1e-9));
  ::testing::Test::RecordProperty("numeric_info_error", Format(e_info));
  ::testing::Test::RecordProperty("numeric_grad_error", Format(e_grad));
}

// H = the oldest 2/3 of the poses (the constant gauge excluded).
std::vector<Key> Historic(const GraphProblem& problem,
                          double fraction = 2.0 / 3.0) {
  const std::vector<Key> keys = problem.Keys();
  const int count = static_cast<int>(fraction * keys.size());
  std::vector<Key> h;
  for (int i = 0; i < count; ++i) {
    if (!problem.IsConstant(keys[i])) h.push_back(keys[i]);
  }
  return h;
}

// ---------------------------------------------------------------------------------
// 1. Against the independent dense reference.

class MarginalizationReferenceTest
    : public ::testing::TestWithParam<VariableType> {
 protected:
  PoseGraph Graph() const {
    return GetParam() == VariableType::kPose2 ? Manhattan60() : Grid40();
  }
};

TEST_P(MarginalizationReferenceTest,
       HistoricFactorsOntoBoundaryAtPerturbedValues) {
  const PoseGraph graph = Graph();
  ASSERT_GT(NumLoopClosures(graph), 3);
  PoseGraph optimum;
  ASSERT_TRUE(SolvePoseGraph(graph, TightOptions(), &optimum).usable);
  const std::map<Key, Eigen::VectorXd> values = ValuesOf(optimum);
  GraphProblem problem;
  BuildProblem(graph, &values, graph.vertices.begin()->first, &problem);
  Perturb(&problem, 0.05, 0.02, 11);

  const std::vector<Key> h = Historic(problem);
  const std::vector<FactorId> factors = FactorsTouching(problem, h);
  const std::vector<Key> b = Boundary(problem, factors, h);
  ASSERT_GE(b.size(), 2u)
      << "loop closures should reach past the odometry boundary";
  // H ∪ B connected to the gauge through these factors: the [H, B] system is
  // PD.
  CheckAgainstReference(problem, factors, h, b, /*full_is_invertible=*/true);
}

TEST_P(MarginalizationReferenceTest, AllFactorsOntoTheLastPoses) {
  const PoseGraph graph = Graph();
  PoseGraph optimum;
  ASSERT_TRUE(SolvePoseGraph(graph, TightOptions(), &optimum).usable);
  const std::map<Key, Eigen::VectorXd> values = ValuesOf(optimum);
  GraphProblem problem;
  BuildProblem(graph, &values, graph.vertices.begin()->first, &problem);
  Perturb(&problem, 0.05, 0.02, 12);

  const std::vector<Key> keys = problem.Keys();
  std::vector<Key> h(keys.begin() + 1, keys.end() - 5);
  std::vector<Key> b(keys.end() - 5, keys.end());
  CheckAgainstReference(problem, problem.FactorIds(), h, b,
                        /*full_is_invertible=*/true);
}

// Orders given by the caller are honoured: shuffled H, reversed B; a constant
// variable listed in B is dropped from the marginal; a factor to a variable in
// neither list holds that variable fixed.
TEST_P(MarginalizationReferenceTest,
       HonoursOrdersConstantsAndUnlistedVariables) {
  const PoseGraph graph = Graph();
  GraphProblem problem;
  BuildProblem(graph, nullptr, graph.vertices.begin()->first, &problem);
  Perturb(&problem, 0.05, 0.02, 13);
  std::vector<Key> h = Historic(problem);
  const std::vector<FactorId> factors = FactorsTouching(problem, h);
  std::vector<Key> b = Boundary(problem, factors, h);
  ASSERT_GE(b.size(), 2u);
  std::mt19937 rng(4);
  std::shuffle(h.begin(), h.end(), rng);
  std::reverse(b.begin(), b.end());
  // Leave the last boundary variable out: it is then fixed.
  const std::vector<Key> b_short(b.begin(), b.end() - 1);
  std::vector<Key> b_with_constant = b_short;
  b_with_constant.insert(b_with_constant.begin() + 1,
                         graph.vertices.begin()->first);
  LinearizedMarginal m;
  const Status st = MarginalizeSparse(problem, factors, h, b_with_constant, &m);
  ASSERT_TRUE(st.ok()) << st.message();
  EXPECT_EQ(m.keys, b_short);
  CheckAgainstReference(problem, factors, h, b_short,
                        /*full_is_invertible=*/true);
  // Reference over [H, B_short] agrees with the call that listed the constant.
  LinearizedMarginal m2;
  ASSERT_TRUE(MarginalizeSparse(problem, factors, h, b_short, &m2).ok());
  EXPECT_LT(RelativeError(m.information, m2.information), 1e-14);
  EXPECT_LT(RelativeError(m.gradient, m2.gradient), 1e-14);
}

// Eliminating nothing returns the factors' own system.
TEST_P(MarginalizationReferenceTest, NothingEliminatedIsTheFactorsSystem) {
  const PoseGraph graph = Graph();
  GraphProblem problem;
  BuildProblem(graph, nullptr, graph.vertices.begin()->first, &problem);
  const std::vector<Key> keys = problem.Keys();
  const std::vector<Key> some(keys.begin() + 10, keys.begin() + 20);
  const std::vector<FactorId> factors = FactorsTouching(problem, some);
  const std::vector<Key> b = Boundary(problem, factors, {});
  LinearizedMarginal sparse, dense;
  ASSERT_TRUE(MarginalizeSparse(problem, factors, {}, b, &sparse).ok());
  ASSERT_TRUE(MarginalizeDense(problem, factors, {}, b, &dense).ok());
  const DenseSystem s = NumericSystem(problem, factors, b);
  EXPECT_LT(RelativeError(sparse.information, s.hessian), 1e-6);
  EXPECT_LT(RelativeError(sparse.gradient, s.gradient), 1e-6);
  EXPECT_LT(RelativeError(dense.information, sparse.information), 1e-14);
}

INSTANTIATE_TEST_SUITE_P(
    BothManifolds, MarginalizationReferenceTest,
    ::testing::Values(VariableType::kPose2, VariableType::kPose3),
    [](const auto& info) {
      return std::string(info.param == VariableType::kPose2 ? "SE2" : "SE3");
    });

// ---------------------------------------------------------------------------------
// 2. The marginal reproduces the full solution.

// The problem without H: every variable outside H at `values`, the factors not
// touching H, and the marginal's cost.
void BuildReducedProblem(const PoseGraph& graph,
                         const std::map<Key, Eigen::VectorXd>& values,
                         const std::set<Key>& h, Key gauge,
                         const LinearizedMarginal& marginal, double threshold,
                         GraphProblem* reduced) {
  for (const auto& [key, vertex] : graph.vertices) {
    if (!h.count(key)) reduced->AddVariable(key, vertex.type, values.at(key));
  }
  reduced->SetConstant(gauge, true);
  for (const Edge& edge : graph.edges) {
    if (!h.count(edge.from) && !h.count(edge.to)) reduced->AddEdge(edge);
  }
  ceres::CostFunction* cost = MakeMarginalCost(marginal, threshold);
  ASSERT_NE(cost, nullptr);
  reduced->AddFactor(cost, marginal.keys);
}

double MaxTangentDistance(const GraphProblem& problem,
                          const std::map<Key, Eigen::VectorXd>& reference) {
  double worst = 0.0;
  for (const Key key : problem.Keys()) {
    const VariableType type = problem.Type(key);
    Eigen::VectorXd d(TangentSize(type));
    MinusWithJacobian(type, problem.Value(key).data(), reference.at(key).data(),
                      d.data(), nullptr);
    worst = std::max(worst, d.cwiseAbs().maxCoeff());
  }
  return worst;
}

void CheckReproducesOptimum(const PoseGraph& graph, Key gauge,
                            const std::map<Key, Eigen::VectorXd>& optimum,
                            const std::vector<Key>* historic, double threshold,
                            int expected_nullity) {
  GraphProblem full;
  BuildProblem(graph, &optimum, gauge, &full);
  const std::vector<Key> h = historic ? *historic : Historic(full);
  const std::vector<FactorId> factors = FactorsTouching(full, h);
  const std::vector<Key> b = Boundary(full, factors, h);
  LinearizedMarginal marginal;
  const Status st = MarginalizeSparse(full, factors, h, b, &marginal);
  ASSERT_TRUE(st.ok()) << st.message();
  if (expected_nullity >= 0) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(marginal.information);
    const Eigen::VectorXd& ev = eig.eigenvalues();
    const double top = ev.maxCoeff();
    int nullity = 0;
    for (int i = 0; i < ev.size(); ++i) nullity += ev[i] <= 1e-10 * top ? 1 : 0;
    ASSERT_EQ(nullity, expected_nullity)
        << ev.head(std::min<int>(8, ev.size())).transpose();
  }
  // At the optimum b_H = 0, so g = b_B: the pull of the rest of the graph on B.
  EXPECT_GT(marginal.gradient.norm(), 1e-6);

  GraphProblem reduced;
  const std::set<Key> hs(h.begin(), h.end());
  BuildReducedProblem(graph, optimum, hs, gauge, marginal, threshold, &reduced);
  Perturb(&reduced, 0.1, 0.03, 21);
  ASSERT_GT(MaxTangentDistance(reduced, optimum), 1e-2);
  ceres::Solver::Summary summary;
  reduced.Solve(TightOptions().ToCeres(), &summary);
  ASSERT_TRUE(summary.IsSolutionUsable()) << summary.FullReport();
  const double distance = MaxTangentDistance(reduced, optimum);
  ::testing::Test::RecordProperty("distance_to_optimum", Format(distance));
  EXPECT_LT(distance, 1e-6) << summary.BriefReport();

  // Without g the marginal would pull B back towards x̄ only by Λ and miss the
  // optimum.
  LinearizedMarginal no_gradient = marginal;
  no_gradient.gradient.setZero();
  GraphProblem wrong;
  BuildReducedProblem(graph, optimum, hs, gauge, no_gradient, threshold,
                      &wrong);
  wrong.Solve(TightOptions().ToCeres(), &summary);
  const double wrong_distance = MaxTangentDistance(wrong, optimum);
  ::testing::Test::RecordProperty("distance_without_g", Format(wrong_distance));
  EXPECT_GT(wrong_distance, 1e-4);
}

TEST(MarginalizationSolutionTest, ReproducesTheBatchOptimumSE2) {
  const PoseGraph graph = Manhattan60();
  PoseGraph optimum;
  ASSERT_TRUE(SolvePoseGraph(graph, TightOptions(), &optimum).usable);
  CheckReproducesOptimum(graph, graph.vertices.begin()->first,
                         ValuesOf(optimum), nullptr, 1e-10, 0);
}

TEST(MarginalizationSolutionTest, ReproducesTheBatchOptimumSE3) {
  const PoseGraph graph = Grid40();
  PoseGraph optimum;
  ASSERT_TRUE(SolvePoseGraph(graph, TightOptions(), &optimum).usable);
  CheckReproducesOptimum(graph, graph.vertices.begin()->first,
                         ValuesOf(optimum), nullptr, 1e-10, 0);
}

// At a non-optimal linearization point: the reduced problem's Gauss-Newton step
// (the rest's factors plus the marginal's linear prior, all linearized at x̄)
// equals the full problem's step on the variables it keeps. Jacobians by
// central differences.
void CheckGaussNewtonStep(const PoseGraph& graph) {
  const Key gauge = graph.vertices.begin()->first;
  GraphProblem full;
  BuildProblem(graph, nullptr, gauge, &full);
  Perturb(&full, 0.05, 0.02, 31);
  const std::map<Key, Eigen::VectorXd> x_bar = ValuesOf(full);
  const std::vector<Key> h = Historic(full);
  const std::vector<FactorId> factors = FactorsTouching(full, h);
  const std::vector<Key> b = Boundary(full, factors, h);
  LinearizedMarginal marginal;
  ASSERT_TRUE(MarginalizeSparse(full, factors, h, b, &marginal).ok());

  const std::set<Key> hs(h.begin(), h.end());
  std::vector<Key> rest;
  for (const Key key : full.Keys()) {
    if (!hs.count(key)) rest.push_back(key);
  }
  std::vector<Key> order = h;
  order.insert(order.end(), rest.begin(), rest.end());
  const DenseSystem fs = NumericSystem(full, full.FactorIds(), order);
  const Eigen::VectorXd step_full = -fs.hessian.llt().solve(fs.gradient);

  GraphProblem reduced;
  BuildReducedProblem(graph, x_bar, hs, gauge, marginal, 1e-12, &reduced);
  const DenseSystem rs = NumericSystem(reduced, reduced.FactorIds(), rest);
  const Eigen::VectorXd step_reduced = -rs.hessian.llt().solve(rs.gradient);
  const int ne = TangentDimensionOf(full, h);
  ASSERT_EQ(step_reduced.size(), step_full.size() - ne);
  EXPECT_GT(step_full.tail(step_reduced.size()).cwiseAbs().maxCoeff(), 1e-3);
  const double e_step =
      RelativeError(step_reduced, step_full.tail(step_reduced.size()));
  ::testing::Test::RecordProperty("step_error", Format(e_step));
  EXPECT_LT(e_step, 1e-6);
  // The reduced cost is the full cost minimized over H up to a constant:
  // compare gradients of the two at x̄ on the kept variables (b_rest + g vs the
  // Schur form).
  const Eigen::VectorXd g_full_schur =
      fs.gradient.tail(rs.dimension) -
      fs.hessian.bottomLeftCorner(rs.dimension, ne) *
          fs.hessian.topLeftCorner(ne, ne).llt().solve(fs.gradient.head(ne));
  EXPECT_LT(RelativeError(rs.gradient, g_full_schur), 1e-6);
}

TEST(MarginalizationSolutionTest, GaussNewtonStepAtNonOptimalPointSE2) {
  CheckGaussNewtonStep(Manhattan60());
}

TEST(MarginalizationSolutionTest, GaussNewtonStepAtNonOptimalPointSE3) {
  CheckGaussNewtonStep(Grid40());
}

// ---------------------------------------------------------------------------------
// 3. Rank-deficient: the history reaches the gauge only through B.

// The infinitesimal rigid motions of `keys` (left-multiplied G ⊞ ε) in the
// tangent coordinates of factors/variable_type.h: dt = a + ω × t, dθ = ω
// (SE(2): ω scalar).
Eigen::MatrixXd RigidMotions(const GraphProblem& problem,
                             const std::vector<Key>& keys) {
  const VariableType type = problem.Type(keys.front());
  const int t = TangentSize(type);
  Eigen::MatrixXd n = Eigen::MatrixXd::Zero(t * keys.size(), t);
  for (size_t k = 0; k < keys.size(); ++k) {
    const Eigen::VectorXd& x = problem.Value(keys[k]);
    const int o = t * static_cast<int>(k);
    if (type == VariableType::kPose2) {
      n(o + 0, 0) = 1.0;
      n(o + 1, 1) = 1.0;
      n(o + 0, 2) = -x[1];
      n(o + 1, 2) = x[0];
      n(o + 2, 2) = 1.0;
    } else {
      n.block<3, 3>(o, 0).setIdentity();
      const Eigen::Vector3d p = x.head<3>();
      // ω × p = −[p]× ω
      Eigen::Matrix3d skew;
      skew << 0, -p.z(), p.y(), p.z(), 0, -p.x(), -p.y(), p.x(), 0;
      n.block<3, 3>(o, 3) = -skew;
      n.block<3, 3>(o + 3, 3).setIdentity();
    }
  }
  return n;
}

class RankDeficientTest : public ::testing::TestWithParam<VariableType> {
 protected:
  void SetUp() override {
    // (A wider world for SE(2), so that some poses do not share a factor with
    // H.)
    graph_ = GetParam() == VariableType::kPose2 ? Manhattan60(3, 6) : Grid40();
    ASSERT_GT(NumLoopClosures(graph_), 3);
    // The gauge is the newest pose that the history (the oldest 2/3) does not
    // touch.
    GraphProblem problem;
    BuildProblem(graph_, nullptr, graph_.vertices.begin()->first, &problem);
    problem.SetConstant(graph_.vertices.begin()->first, false);
    const std::vector<Key> h = Historic(problem);
    const std::vector<Key> b =
        Boundary(problem, FactorsTouching(problem, h), h);
    std::set<Key> touched(h.begin(), h.end());
    touched.insert(b.begin(), b.end());
    bool found = false;
    for (auto it = graph_.vertices.rbegin(); it != graph_.vertices.rend();
         ++it) {
      if (!touched.count(it->first)) {
        gauge_ = it->first;
        found = true;
        break;
      }
    }
    ASSERT_TRUE(found) << "every pose shares a factor with the history";
  }
  PoseGraph graph_;
  Key gauge_ = 0;
};

TEST_P(RankDeficientTest, NullSpaceIsTheRigidMotions) {
  GraphProblem problem;
  BuildProblem(graph_, nullptr, gauge_, &problem);
  Perturb(&problem, 0.05, 0.02, 41);
  const std::vector<Key> h = Historic(problem);
  const std::vector<FactorId> factors = FactorsTouching(problem, h);
  for (const FactorId id : factors) {
    for (const Key key : problem.FactorKeys(id)) ASSERT_NE(key, gauge_);
  }
  const std::vector<Key> b = Boundary(problem, factors, h);
  ASSERT_GE(b.size(), 2u);

  LinearizedMarginal sparse, dense;
  const Status st = MarginalizeSparse(problem, factors, h, b, &sparse);
  ASSERT_TRUE(st.ok()) << st.message();
  ASSERT_TRUE(MarginalizeDense(problem, factors, h, b, &dense).ok());
  EXPECT_LT(RelativeError(sparse.information, dense.information), 1e-9);
  EXPECT_LT(RelativeError(sparse.gradient, dense.gradient), 1e-9);

  // Against the numeric reference (Schur complement only: [H, B] is singular
  // here).
  std::vector<Key> order = h;
  order.insert(order.end(), b.begin(), b.end());
  const DenseSystem system = NumericSystem(problem, factors, order);
  const DenseMarginal ref =
      DenseReference(system, TangentDimensionOf(problem, h), false);
  EXPECT_LT(RelativeError(sparse.information, ref.information), 1e-6);
  EXPECT_LT(RelativeError(sparse.gradient, ref.gradient), 1e-6);

  const Eigen::MatrixXd& lambda = sparse.information;
  const int t = TangentSize(GetParam());
  const int n = sparse.TangentDimension();
  EXPECT_TRUE(IsPositiveSemiDefinite(lambda, 1e-9));
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(lambda);
  const Eigen::VectorXd& ev = eig.eigenvalues();
  const double top = ev.maxCoeff();
  for (int i = 0; i < t; ++i)
    EXPECT_LT(std::abs(ev[i]), 1e-10 * top) << i << ": " << ev[i];
  EXPECT_GT(ev[t], 1e-7 * top) << ev.head(t + 1).transpose();
  // The null space is exactly the rigid motions of B, and g is orthogonal to
  // it.
  const Eigen::MatrixXd motions = RigidMotions(problem, b);
  EXPECT_LT((lambda * motions).cwiseAbs().maxCoeff(),
            1e-10 * top * motions.cwiseAbs().maxCoeff());
  EXPECT_LT((motions.transpose() * sparse.gradient).cwiseAbs().maxCoeff(),
            1e-9 * sparse.gradient.norm() * motions.norm());

  Eigen::MatrixXd r;
  Eigen::VectorXd r0;
  ASSERT_TRUE(SquareRootOfMarginal(sparse, 1e-10, &r, &r0));
  EXPECT_EQ(r.rows(), n - t);
  EXPECT_EQ(r.cols(), n);
  EXPECT_EQ(r0.size(), n - t);
  EXPECT_LT(RelativeError(r.transpose() * r, lambda), 1e-9);
  EXPECT_LT(RelativeError(r.transpose() * r0, sparse.gradient), 1e-8);
}

// The rank-deficient marginal still reproduces the optimum (the gauge is in the
// rest).
TEST_P(RankDeficientTest, ReproducesTheOptimum) {
  const std::map<Key, Eigen::VectorXd> optimum = SolveWithGauge(graph_, gauge_);
  CheckReproducesOptimum(graph_, gauge_, optimum, nullptr, 1e-10,
                         TangentSize(GetParam()));
}

INSTANTIATE_TEST_SUITE_P(
    BothManifolds, RankDeficientTest,
    ::testing::Values(VariableType::kPose2, VariableType::kPose3),
    [](const auto& info) {
      return std::string(info.param == VariableType::kPose2 ? "SE2" : "SE3");
    });

// SquareRootOfMarginal on a full-rank marginal: square R, RᵀR = Λ, Rᵀr₀ = g.
TEST(SquareRootOfMarginalTest, FullRankAndEmpty) {
  const PoseGraph graph = Manhattan60();
  GraphProblem problem;
  BuildProblem(graph, nullptr, graph.vertices.begin()->first, &problem);
  const std::vector<Key> h = Historic(problem);
  const std::vector<FactorId> factors = FactorsTouching(problem, h);
  const std::vector<Key> b = Boundary(problem, factors, h);
  LinearizedMarginal m;
  ASSERT_TRUE(MarginalizeSparse(problem, factors, h, b, &m).ok());
  Eigen::MatrixXd r;
  Eigen::VectorXd r0;
  ASSERT_TRUE(SquareRootOfMarginal(m, 1e-12, &r, &r0));
  EXPECT_EQ(r.rows(), m.TangentDimension());
  EXPECT_LT(RelativeError(r.transpose() * r, m.information), 1e-10);
  EXPECT_LT(RelativeError(r.transpose() * r0, m.gradient), 1e-9);

  LinearizedMarginal zero = m;
  zero.information.setZero();
  zero.gradient.setZero();
  EXPECT_FALSE(SquareRootOfMarginal(zero, 1e-12, &r, &r0));
  EXPECT_EQ(MakeMarginalCost(zero, 1e-12), nullptr);
  EXPECT_FALSE(SquareRootOfMarginal(LinearizedMarginal(), 1e-12, &r, &r0));
}

// The square root's two routes: a well-conditioned Λ takes its Cholesky factor (R upper
// triangular), one with an eigenvalue near the cut the eigen-decomposition (that
// direction kept above the cut, dropped below it); each is a square root of what it
// keeps, and the projected marginal it returns equals RᵀR and Rᵀr₀. The PSD check
// agrees on both sides of its tolerance.
TEST(SquareRootOfMarginalTest, CholeskyOnlyAwayFromTheCut) {
  const int n = 12;
  std::mt19937 random(11);
  std::normal_distribution<double> normal;
  Eigen::MatrixXd q(n, n);
  for (int i = 0; i < q.size(); ++i) q.data()[i] = normal(random);
  const Eigen::MatrixXd basis = Eigen::HouseholderQR<Eigen::MatrixXd>(q).householderQ();
  auto marginal = [&](double smallest) {
    Eigen::VectorXd spectrum = Eigen::VectorXd::LinSpaced(n, 1.0, 100.0);
    spectrum[0] = 100.0 * smallest;
    LinearizedMarginal m;
    m.keys.resize(4);
    m.types.assign(4, VariableType::kPose2);
    m.linearization_point = Eigen::VectorXd::Zero(n);
    m.information = basis * spectrum.asDiagonal() * basis.transpose();
    // With a part along the weak direction, which a dropped direction takes out of g.
    m.gradient = m.information * Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); }) +
                 basis.col(0);
    return m;
  };
  const double cut = 1e-10;
  for (const double smallest : {1e-3, 5e-10, 5e-11}) {  // relative to the largest
    const LinearizedMarginal m = marginal(smallest);
    Eigen::MatrixXd r;
    Eigen::VectorXd r0;
    LinearizedMarginal projected;
    ASSERT_TRUE(SquareRootOfMarginal(m, cut, &r, &r0, &projected));
    const bool kept = smallest > cut;
    // The projection formed from what was dropped is what R and r₀ carry.
    EXPECT_LT(RelativeError(projected.information, r.transpose() * r), 1e-9) << smallest;
    EXPECT_LT(RelativeError(projected.gradient, r.transpose() * r0), 1e-9) << smallest;
    EXPECT_EQ(projected.keys, m.keys);
    EXPECT_EQ(r.rows(), kept ? n : n - 1) << smallest;
    EXPECT_EQ(r.isUpperTriangular(), smallest == 1e-3) << smallest;
    // What R keeps: Λ itself, or Λ without the dropped direction.
    Eigen::MatrixXd expected = m.information;
    if (!kept) {
      const Eigen::VectorXd v = basis.col(0);
      expected -= (v.dot(m.information * v)) * v * v.transpose();
    }
    EXPECT_LT(RelativeError(r.transpose() * r, expected), 1e-9) << smallest;
    if (kept) {
      EXPECT_LT(RelativeError(r.transpose() * r0, m.gradient), 1e-6) << smallest;
    }
    EXPECT_TRUE(IsPositiveSemiDefinite(m.information, 1e-8)) << smallest;
  }
  // Indefinite beyond the tolerance: the Cholesky fails and the eigenvalues decide.
  LinearizedMarginal indefinite = marginal(1e-3);
  const Eigen::VectorXd v = basis.col(0);
  indefinite.information -= 1.0 * v * v.transpose();
  EXPECT_FALSE(IsPositiveSemiDefinite(indefinite.information, 1e-8));
  // Indefinite within it (rounding of a semi-definite matrix): accepted.
  LinearizedMarginal rounding = marginal(1e-3);
  rounding.information -= (0.1 + 1e-9 * 100.0) * v * v.transpose();
  EXPECT_TRUE(IsPositiveSemiDefinite(rounding.information, 1e-8));
}

// A marginal with information k·unit·k, the unit-diagonal `unit` under the diagonal
// change of units k_i = 10^(-2 .. 2), and a random gradient (`seed`); `k` gets the
// units. The matrices alone: SquareRootOfMarginal reads no keys.
LinearizedMarginal InUnits(const Eigen::MatrixXd& unit, unsigned seed, Eigen::VectorXd* k) {
  const int n = static_cast<int>(unit.rows());
  k->resize(n);
  for (int i = 0; i < n; ++i) (*k)[i] = std::pow(10.0, -2.0 + 4.0 * i / (n - 1));
  LinearizedMarginal m;
  m.linearization_point = Eigen::VectorXd::Zero(n);
  m.information = k->asDiagonal() * unit * k->asDiagonal();
  std::mt19937 random(seed);
  std::normal_distribution<double> normal;
  m.gradient = Eigen::VectorXd::NullaryExpr(n, [&] { return normal(random); });
  return m;
}

// The eigenvalue floor on a known spectrum, in units of the prior's own diagonal: Λ =
// KΛ̃K with K a diagonal of scales from 1e-2 to 1e2 (metres against radians) and Λ̃ of
// unit diagonal, 2×2 blocks [1 c; c 1] with eigenvalues 1 ± c: c = 1 (a null
// direction), 1 − 1e-6 and 1 − 1e-4 (weak, below the floor), 0.5 (above). The weak
// ones are raised to the floor (Λ' = K Λ̃' K), the null one stays dropped (g loses its
// part there, as without a floor), g keeps its part along the raised directions, and
// R, r₀ and the projected marginal agree. A Λ above the floor is unchanged (and keeps
// its Cholesky route).
TEST(SquareRootOfMarginalTest, FloorRaisesOnlyTheWeakInformedDirectionsInScaledUnits) {
  const double floor = 1e-3;
  const std::vector<double> couplings = {1.0, 1.0 - 1e-6, 1.0 - 1e-4, 0.5};
  const int n = 2 * static_cast<int>(couplings.size());
  Eigen::MatrixXd unit = Eigen::MatrixXd::Zero(n, n), raised = unit;
  const double h = std::sqrt(0.5);
  Eigen::VectorXd null = Eigen::VectorXd::Zero(n);
  for (size_t i = 0; i < couplings.size(); ++i) {
    const int o = 2 * static_cast<int>(i);
    const double c = couplings[i];
    unit.block<2, 2>(o, o) << 1.0, c, c, 1.0;
    // Eigenvectors (1, 1)/√2 with 1 + c and (1, -1)/√2 with 1 - c.
    Eigen::Matrix2d v;
    v << h, h, h, -h;
    const double weak = 1.0 - c;
    const double kept_weak = weak == 0.0 ? 0.0 : std::max(weak, floor);
    raised.block<2, 2>(o, o) =
        v * Eigen::Vector2d(1.0 + c, kept_weak).asDiagonal() * v.transpose();
    if (weak == 0.0) null.segment<2>(o) << h, -h;
  }
  Eigen::VectorXd k;
  const LinearizedMarginal m = InUnits(unit, 12, &k);
  Eigen::MatrixXd r;
  Eigen::VectorXd r0;
  LinearizedMarginal projected;
  ASSERT_TRUE(SquareRootOfMarginal(m, 1e-10, &r, &r0, &projected, floor));
  const Eigen::MatrixXd expected = k.asDiagonal() * raised * k.asDiagonal();
  EXPECT_EQ(r.rows(), n - 1);
  EXPECT_LT(RelativeError(r.transpose() * r, expected), 1e-9);
  EXPECT_LT(RelativeError(projected.information, expected), 1e-9);
  // g without its part along the null direction ν of Λ̃, mapped back: g − Kν νᵀK⁻¹g.
  const Eigen::VectorXd g_range =
      m.gradient - k.cwiseProduct(null) * null.dot(k.cwiseInverse().cwiseProduct(m.gradient));
  EXPECT_LT(RelativeError(r.transpose() * r0, g_range), 1e-9);
  EXPECT_LT(RelativeError(projected.gradient, g_range), 1e-9);
  // The weakest direction's curvature, w = K⁻¹(0, 0, 1, −1)/√2: the floor with it, 1e-6
  // without.
  Eigen::VectorXd w = Eigen::VectorXd::Zero(n);
  w.segment<2>(2) << h, -h;
  w = k.cwiseInverse().cwiseProduct(w);
  EXPECT_NEAR(w.dot(projected.information * w), floor, 1e-12);
  ASSERT_TRUE(SquareRootOfMarginal(m, 1e-12, &r, &r0, &projected, 0.0));
  EXPECT_NEAR(w.dot(projected.information * w), 1e-6, 1e-12);
  // Above the floor but badly scaled (units from 1e-2 to 1e2: Λ's own rcond, ~3e-9, is
  // below the cut's test): still a square root of Λ itself, nothing dropped, by the
  // Cholesky factor of Λ̃ through S (R = L̃ᵀS⁻¹, upper triangular).
  {
    Eigen::VectorXd wide(n);
    for (int i = 0; i < n; ++i) wide[i] = std::pow(10.0, -2.0 + 4.0 * i / (n - 1));
    LinearizedMarginal badly_scaled = m;
    badly_scaled.information =
        wide.asDiagonal() * (unit + Eigen::MatrixXd::Identity(n, n)) * wide.asDiagonal();
    ASSERT_TRUE(SquareRootOfMarginal(badly_scaled, 1e-10, &r, &r0, &projected, floor));
    EXPECT_EQ(r.rows(), n);
    EXPECT_TRUE(r.isUpperTriangular());
    EXPECT_LT(RelativeError(r.transpose() * r, badly_scaled.information), 1e-10);
    EXPECT_LT(RelativeError(r.transpose() * r0, badly_scaled.gradient), 1e-10);
    EXPECT_EQ(projected.information, badly_scaled.information);
  }
  // Above the floor (and well conditioned): unchanged, by the Cholesky route.
  LinearizedMarginal strong = m;
  strong.information = unit + Eigen::MatrixXd::Identity(n, n);
  ASSERT_TRUE(SquareRootOfMarginal(strong, 1e-10, &r, &r0, &projected, floor));
  EXPECT_TRUE(r.isUpperTriangular());
  EXPECT_LT(RelativeError(r.transpose() * r, strong.information), 1e-10);
  EXPECT_LT(RelativeError(projected.information, strong.information), 1e-12);
}

// FloorScope::kAllDirections (MakeMarginalCost's FloorMarginalOnAllDirections) on the
// same blocks plus one coordinate Λ does not inform (a zero row and column, an entry of
// g on it): the null direction is raised to the floor too, nothing is dropped on the
// informed coordinates, g keeps all its part there, and c = ½ g_Iᵀ Λ'_II⁻¹ g_I; the
// uninformed coordinate keeps a zero row and column (nothing pins a variable the summary
// says nothing about). SquareRootOfMarginal's floor drops that null direction instead.
TEST(SquareRootOfMarginalTest, FloorOnAllDirectionsRaisesTheNullOnesTooAmongTheInformed) {
  const double floor = 1e-3;
  const std::vector<double> couplings = {1.0, 1.0 - 1e-6, 0.5};
  const int informed = 2 * static_cast<int>(couplings.size());
  const int n = informed + 1;  // the last coordinate uninformed
  Eigen::MatrixXd unit = Eigen::MatrixXd::Zero(n, n), raised = unit;
  const double h = std::sqrt(0.5);
  Eigen::Matrix2d v;
  v << h, h, h, -h;
  for (size_t i = 0; i < couplings.size(); ++i) {
    const int o = 2 * static_cast<int>(i);
    const double c = couplings[i];
    unit.block<2, 2>(o, o) << 1.0, c, c, 1.0;
    raised.block<2, 2>(o, o) =
        v * Eigen::Vector2d(1.0 + c, std::max(1.0 - c, floor)).asDiagonal() * v.transpose();
  }
  Eigen::VectorXd k;
  const LinearizedMarginal m = InUnits(unit, 13, &k);
  LinearizedMarginal floored;
  double constant = -1.0;
  ASSERT_TRUE(FloorMarginalOnAllDirections(m, floor, &floored, &constant));
  const Eigen::MatrixXd expected = k.asDiagonal() * raised * k.asDiagonal();
  EXPECT_LT(RelativeError(floored.information, expected), 1e-9);
  EXPECT_EQ(floored.information.row(n - 1).norm(), 0.0);
  Eigen::VectorXd g_informed = m.gradient;
  g_informed[n - 1] = 0.0;
  EXPECT_EQ(floored.gradient, g_informed);
  const Eigen::VectorXd g = g_informed.head(informed);
  const double expected_constant =
      0.5 * g.dot(expected.topLeftCorner(informed, informed).ldlt().solve(g));
  EXPECT_NEAR(constant, expected_constant, 1e-9 * expected_constant);
  // The null direction of the first block, ν = K⁻¹(1, −1)/√2: the floor's curvature
  // (kInformedDirections drops it: none).
  Eigen::VectorXd nu = Eigen::VectorXd::Zero(n);
  nu.head<2>() << h, -h;
  nu = k.cwiseInverse().cwiseProduct(nu);
  EXPECT_NEAR(nu.dot(floored.information * nu), floor, 1e-12);
  Eigen::MatrixXd r;
  Eigen::VectorXd r0;
  LinearizedMarginal projected;
  ASSERT_TRUE(SquareRootOfMarginal(m, 1e-10, &r, &r0, &projected, floor));
  EXPECT_NEAR(nu.dot(projected.information * nu), 0.0, 1e-12);
  // Above the floor on every informed direction and nothing uninformed: unchanged.
  LinearizedMarginal strong = m;
  strong.information = Eigen::MatrixXd::Identity(n, n) + 0.5 * unit;
  ASSERT_TRUE(FloorMarginalOnAllDirections(strong, floor, &floored));
  EXPECT_EQ(floored.information, strong.information);
  EXPECT_EQ(floored.gradient, strong.gradient);
}

// Eliminating every variable leaves an empty marginal, which carries no
// information (the sparse path with eliminated variables but none kept; note that
// with Eigen assertions on, i.e. a Debug build, MarginalizeSparse currently aborts
// here: its diagonal shift takes maxCoeff() of an empty vector).
TEST(SquareRootOfMarginalTest, EverythingEliminatedIsEmpty) {
  const PoseGraph graph = Manhattan60();
  GraphProblem problem;
  BuildProblem(graph, nullptr, graph.vertices.begin()->first, &problem);
  // The covariance route too (a loop-closure package whose only historic variable is
  // the constant gauge keeps nothing: it crashed in the eigensolver of a 0x0 matrix).
  for (const int route : {0, 1, 2}) {
    LinearizedMarginal m;
    const Status s =
        route == 0 ? MarginalizeSparse(problem, problem.FactorIds(), problem.Keys(), {}, &m)
        : route == 1
            ? MarginalizeDense(problem, problem.FactorIds(), problem.Keys(), {}, &m)
            : MarginalizeThroughCovariance(problem, problem.FactorIds(), problem.Keys(), {}, &m);
    ASSERT_TRUE(s.ok()) << s.message();
    EXPECT_TRUE(m.empty());
    EXPECT_EQ(m.TangentDimension(), 0);
    EXPECT_EQ(m.information.size(), 0);
    Eigen::MatrixXd r;
    Eigen::VectorXd r0;
    EXPECT_FALSE(SquareRootOfMarginal(m, 1e-12, &r, &r0));
    EXPECT_EQ(MakeMarginalCost(m, 1e-12), nullptr);
  }
}

// ---------------------------------------------------------------------------------
// 4. Errors.

TEST(MarginalizationErrorTest, UnconstrainedEliminatedVariableIsNotDetermined) {
  const PoseGraph graph = Manhattan60();
  GraphProblem problem;
  BuildProblem(graph, nullptr, graph.vertices.begin()->first, &problem);
  // Factors of pose 30 only; pose 5 is eliminated though none of them touches
  // it.
  const std::vector<FactorId> factors = problem.FactorsOf(30);
  const std::vector<Key> b = Boundary(problem, factors, {});
  for (const std::vector<Key>& eliminate :
       {std::vector<Key>{5}, std::vector<Key>{30, 5},
        std::vector<Key>{5, 30}}) {
    std::vector<Key> keep;
    for (const Key key : b) {
      if (std::find(eliminate.begin(), eliminate.end(), key) ==
          eliminate.end()) {
        keep.push_back(key);
      }
    }
    LinearizedMarginal m;
    const Status sparse =
        MarginalizeSparse(problem, factors, eliminate, keep, &m);
    EXPECT_FALSE(sparse.ok());
    EXPECT_NE(sparse.message().find("not determined"), std::string::npos)
        << sparse.message();
    const Status dense =
        MarginalizeDense(problem, factors, eliminate, keep, &m);
    EXPECT_FALSE(dense.ok());
    EXPECT_NE(dense.message().find("not determined"), std::string::npos)
        << dense.message();
  }
}

TEST(MarginalizationErrorTest, UnknownOrRepeatedVariables) {
  const PoseGraph graph = Manhattan60();
  GraphProblem problem;
  BuildProblem(graph, nullptr, graph.vertices.begin()->first, &problem);
  const std::vector<FactorId> factors = problem.FactorsOf(30);
  LinearizedMarginal m;
  Status s = MarginalizeSparse(problem, factors, {30}, {29, 31, 1000}, &m);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("unknown"), std::string::npos) << s.message();
  s = MarginalizeSparse(problem, factors, {30}, {29, 30, 31}, &m);
  EXPECT_FALSE(s.ok());
  EXPECT_NE(s.message().find("twice"), std::string::npos) << s.message();
}

// ---------------------------------------------------------------------------------
// 5. IsPositiveSemiDefinite.

TEST(IsPositiveSemiDefiniteTest, AcceptsPsdAndRejectsTheRest) {
  Eigen::MatrixXd a(3, 2);
  a << 1, 2, 3, 4, 5, 7;
  const Eigen::MatrixXd psd = a * a.transpose();  // rank 2
  EXPECT_TRUE(IsPositiveSemiDefinite(psd, 1e-9));
  EXPECT_TRUE(IsPositiveSemiDefinite(Eigen::MatrixXd::Identity(4, 4), 1e-9));
  EXPECT_TRUE(IsPositiveSemiDefinite(Eigen::MatrixXd::Zero(3, 3), 1e-9));
  EXPECT_TRUE(IsPositiveSemiDefinite(Eigen::MatrixXd(0, 0), 1e-9));

  Eigen::MatrixXd indefinite(2, 2);
  indefinite << 1, 2, 2, 1;  // eigenvalues 3, -1
  EXPECT_FALSE(IsPositiveSemiDefinite(indefinite, 1e-9));
  EXPECT_FALSE(IsPositiveSemiDefinite(-Eigen::MatrixXd::Identity(3, 3), 1e-9));
  // Slightly negative beyond the tolerance, and within it.
  Eigen::MatrixXd nearly = psd;
  nearly -= 1e-6 * psd.cwiseAbs().maxCoeff() * Eigen::MatrixXd::Identity(3, 3);
  EXPECT_FALSE(IsPositiveSemiDefinite(nearly, 1e-9));
  EXPECT_TRUE(IsPositiveSemiDefinite(nearly, 1e-4));

  Eigen::MatrixXd nonsymmetric = Eigen::MatrixXd::Identity(3, 3);
  nonsymmetric(0, 1) = 0.5;
  EXPECT_FALSE(IsPositiveSemiDefinite(nonsymmetric, 1e-9));

  Eigen::MatrixXd nan = Eigen::MatrixXd::Identity(3, 3);
  nan(1, 1) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(IsPositiveSemiDefinite(nan, 1e-9));
  Eigen::MatrixXd inf = Eigen::MatrixXd::Identity(3, 3);
  inf(2, 2) = std::numeric_limits<double>::infinity();
  EXPECT_FALSE(IsPositiveSemiDefinite(inf, 1e-9));

  EXPECT_FALSE(IsPositiveSemiDefinite(Eigen::MatrixXd::Identity(3, 2), 1e-9));
}

}  // namespace
}  // namespace csslam
