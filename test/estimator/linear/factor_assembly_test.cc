// FactorAssembly (estimator/linear/factor_assembly.h), through AddNormalEquations and
// directly, against central differences in tangent coordinates, away from the optimum
// with one pose held fixed, in SE(2) and SE(3): relative-pose factors and a pose prior
// (the fixed-size path), landmark observations (SE(3): the general path), and prior
// factors (MarginalPriorCost) away from their points, with identity Jacobians (SE(2))
// and through the Minus map's (SE(3)). b against the cost's gradient; H against
// Σ J_zᵀJ_z + Σ J_δᵀΛJ_δ with the Jacobians by differences; the cost against a direct
// sum; the upper-triangle pairs (the window solver's) mirrored against both triangles'.

#include "estimator/linear/factor_assembly.h"

#include <cmath>
#include <random>
#include <vector>

#include <ceres/cost_function.h>
#include <gtest/gtest.h>

#include "datasets/synthetic.h"
#include "estimator/graph_problem.h"
#include "estimator/linear/normal_equations.h"
#include "estimator/marginal_prior_cost.h"
#include "factors/cost_functions.h"
#include "factors/pose_manifolds.h"
#include "test/prior_at.h"
#include "test/tangent_fixture.h"

namespace csslam {
namespace {

constexpr double kStep = 1e-6;

struct Fixture : TangentFixture {
  explicit Fixture(bool se3) {
    PoseGraph graph;
    if (se3) {
      Grid3dOptions options;
      options.poses = 10;
      options.grid_size = 2;
      graph = GenerateGrid3d(options);
    } else {
      ManhattanOptions options;
      options.poses = 12;
      options.grid_size = 3;
      options.loop_closure_probability = 0.7;
      graph = GenerateManhattan(options);
    }
    std::mt19937 random(5);
    std::normal_distribution<double> normal;
    for (const auto& [key, vertex] : graph.vertices) {
      // Away from the optimum: every coordinate nudged.
      const VariableType type = vertex.type;
      Eigen::VectorXd nudge(TangentSize(type)), value(AmbientSize(type));
      for (int i = 0; i < nudge.size(); ++i) nudge[i] = 0.1 * normal(random);
      ManifoldPlus(type, vertex.value.data(), nudge.data(), value.data());
      problem.AddVariable(key, type, value);
      keys.push_back(key);
    }
    problem.SetConstant(keys[0], true);
    for (const Edge& edge : graph.edges) factors.push_back(problem.AddEdge(edge));
    const VariableType pose = problem.Type(keys[1]);
    const int n = TangentSize(pose);
    // A pose prior (one block, the fixed-size path).
    Eigen::VectorXd prior_value(AmbientSize(pose));
    Eigen::VectorXd shift = Eigen::VectorXd::Constant(n, 0.2);
    ManifoldPlus(pose, problem.Value(keys[3]).data(), shift.data(), prior_value.data());
    factors.push_back(problem.AddFactor(
        MakePosePriorCost(pose, prior_value, 4.0 * Eigen::MatrixXd::Identity(n, n)),
        {keys[3]}));
    if (se3) {
      // A landmark seen from three poses (the general path: 3 residuals over 6 + 3).
      const Key landmark = keys.back() + 1000;
      problem.AddVariable(landmark, VariableType::kPoint3, Eigen::Vector3d(1.0, 2.0, 0.5));
      keys.push_back(landmark);
      for (const int i : {1, 4, 6}) {
        factors.push_back(problem.AddFactor(
            MakePointObservationCost(Eigen::Vector3d(0.3 * i, 1.0, -0.2),
                                     Eigen::Matrix3d::Identity(), Eigen::VectorXd()),
            {keys[i], landmark}));
      }
    }
    // Prior factors centred away from the current values: over a free pose, the
    // constant one and another free one (listed out of order); and the sparsified
    // summaries' one- and two-pose pieces (SE(3): their fixed-size products), one with
    // the constant pose.
    const std::vector<std::vector<Key>> pieces = {{keys[5], keys[0], keys[2]},
                                                  {keys[7]},
                                                  {keys[8], keys[6]},
                                                  {keys[0], keys[4]}};
    for (const std::vector<Key>& piece : pieces) {
      LinearizedMarginal marginal = PriorAt(problem, piece);
      for (size_t i = 0, a = 0; i < marginal.keys.size(); ++i) {
        Eigen::VectorXd moved(AmbientSize(pose));
        ManifoldPlus(pose, marginal.linearization_point.data() + a, shift.data(),
                     moved.data());
        marginal.linearization_point.segment(a, moved.size()) = moved;
        a += moved.size();
      }
      const int m = static_cast<int>(piece.size()) * n;
      Eigen::MatrixXd a(m, m);
      for (int i = 0; i < a.size(); ++i) a.data()[i] = normal(random);
      marginal.information = a.transpose() * a + Eigen::MatrixXd::Identity(m, m);
      marginal.gradient.resize(m);
      for (int i = 0; i < m; ++i) marginal.gradient[i] = normal(random);
      factors.push_back(
          problem.AddFactor(new MarginalPriorCost(marginal, 0.25), marginal.keys));
    }
    LayOut();
  }
  // A factor's residual, or a prior factor's δ = x ⊟ x̄.
  Eigen::VectorXd Residual(FactorId id) const {
    const GraphProblem::FactorView view = problem.ViewFactor(id);
    if (const MarginalPriorCost* prior = AsMarginalPrior(view.cost)) {
      const LinearizedMarginal& marginal = prior->marginal();
      Eigen::VectorXd delta(marginal.TangentDimension());
      for (size_t i = 0, a = 0, t = 0; i < marginal.keys.size(); ++i) {
        MinusWithJacobian(marginal.types[i], problem.Value(marginal.keys[i]).data(),
                          marginal.linearization_point.data() + a, delta.data() + t, nullptr);
        a += AmbientSize(marginal.types[i]);
        t += TangentSize(marginal.types[i]);
      }
      return delta;
    }
    std::vector<const double*> parameters;
    for (const Key key : *view.keys) parameters.push_back(problem.Value(key).data());
    Eigen::VectorXd r(view.cost->num_residuals());
    EXPECT_TRUE(view.cost->Evaluate(parameters.data(), r.data(), nullptr));
    return r;
  }
  double Cost() const {
    double cost = 0.0;
    for (const FactorId id : factors) {
      const Eigen::VectorXd r = Residual(id);
      if (const MarginalPriorCost* prior = AsMarginalPrior(problem.CostFunction(id))) {
        const LinearizedMarginal& marginal = prior->marginal();
        cost += 0.5 * r.dot(marginal.information * r) + marginal.gradient.dot(r) +
                prior->constant();
      } else {
        cost += 0.5 * r.squaredNorm();
      }
    }
    return cost;
  }
  // Σ J_zᵀJ_z + Σ J_δᵀΛJ_δ with each factor's Jacobian by central differences.
  Eigen::MatrixXd GaussNewtonByDifferences() {
    const std::vector<Eigen::VectorXd> base = Values();
    Eigen::MatrixXd hessian = Eigen::MatrixXd::Zero(dimension, dimension);
    for (const FactorId id : factors) {
      Eigen::MatrixXd j(Residual(id).size(), dimension);
      for (int c = 0; c < dimension; ++c) {
        Eigen::VectorXd epsilon = Eigen::VectorXd::Zero(dimension);
        epsilon[c] = kStep;
        Set(base, epsilon);
        const Eigen::VectorXd plus = Residual(id);
        epsilon[c] = -kStep;
        Set(base, epsilon);
        j.col(c) = (plus - Residual(id)) / (2.0 * kStep);
      }
      const MarginalPriorCost* prior = AsMarginalPrior(problem.CostFunction(id));
      hessian += prior != nullptr ? Eigen::MatrixXd(j.transpose() * prior->marginal().information * j)
                                  : Eigen::MatrixXd(j.transpose() * j);
    }
    Set(base, Eigen::VectorXd::Zero(dimension));
    return hessian;
  }
  Eigen::VectorXd GradientByDifferences() {
    const std::vector<Eigen::VectorXd> base = Values();
    Eigen::VectorXd gradient(dimension);
    for (int c = 0; c < dimension; ++c) {
      Eigen::VectorXd epsilon = Eigen::VectorXd::Zero(dimension);
      epsilon[c] = kStep;
      Set(base, epsilon);
      const double plus = Cost();
      epsilon[c] = -kStep;
      Set(base, epsilon);
      gradient[c] = (plus - Cost()) / (2.0 * kStep);
    }
    Set(base, Eigen::VectorXd::Zero(dimension));
    return gradient;
  }
};

// Collects the pairs into a dense matrix: both triangles as given, or the upper
// triangle's blocks mirrored (the diagonal blocks' upper triangles).
class DenseSink {
 public:
  DenseSink(int n, bool mirror) : hessian_(Eigen::MatrixXd::Zero(n, n)), mirror_(mirror) {}
  template <typename Block>
  void operator()(const FactorAssembly::Pair& /*pair*/, const PlacedVariable& a,
                  const PlacedVariable& b, const Block& block) {
    if (!mirror_) {
      hessian_.block(a.offset, b.offset, a.tangent, b.tangent) += block;
      return;
    }
    for (int c = 0; c < b.tangent; ++c) {
      for (int r = 0; r < a.tangent; ++r) {
        if (&a == &b && r > c) continue;
        hessian_(a.offset + r, b.offset + c) += block(r, c);
        if (&a != &b || r != c) hessian_(b.offset + c, a.offset + r) += block(r, c);
      }
    }
  }
  const Eigen::MatrixXd& hessian() const { return hessian_; }

 private:
  Eigen::MatrixXd hessian_;
  bool mirror_;
};

class FactorAssemblyTest : public ::testing::TestWithParam<bool> {};

TEST_P(FactorAssemblyTest, NormalEquationsMatchDifferences) {
  Fixture f(GetParam());
  Eigen::VectorXd gradient = Eigen::VectorXd::Zero(f.dimension);
  Eigen::MatrixXd hessian = Eigen::MatrixXd::Zero(f.dimension, f.dimension);
  ASSERT_TRUE(AddNormalEquations(f.problem, f.factors, f.Placement(), &gradient,
                                 [&](int row, int col, const Eigen::MatrixXd& block) {
                                   hessian.block(row, col, block.rows(), block.cols()) += block;
                                 })
                  .ok());
  const Eigen::VectorXd numeric_gradient = f.GradientByDifferences();
  EXPECT_LT((gradient - numeric_gradient).norm(), 1e-6 * (1.0 + numeric_gradient.norm()));
  EXPECT_GT(gradient.norm(), 1.0);  // away from the optimum: a real test
  const Eigen::MatrixXd reference = f.GaussNewtonByDifferences();
  EXPECT_LT((hessian - reference).norm(), 1e-6 * reference.norm());
  // Symmetric: to the bit with identity Jacobians; JᵀΛJ's two triangles round apart.
  EXPECT_LE((hessian - hessian.transpose()).norm(), 1e-14 * hessian.norm());
  if (!GetParam()) {
    EXPECT_EQ(hessian, hessian.transpose());
  }
}

TEST_P(FactorAssemblyTest, UpperPairsAreBothTrianglesUpperHalfAndTheCostIsTheSum) {
  Fixture f(GetParam());
  std::vector<PlacedVariable> variables;
  auto lookup = [&](Key key, const double** data, VariableType* type) {
    *data = f.problem.Value(key).data();
    *type = f.problem.Type(key);
    for (size_t i = 0; i < f.keys.size(); ++i) {
      if (f.keys[i] != key) continue;
      if (f.offsets[i] < 0) return -1;
      for (size_t v = 0; v < variables.size(); ++v) {
        if (variables[v].key == key) return static_cast<int>(v);
      }
      variables.push_back(PlacedVariable{key, *type, TangentSize(*type), AmbientSize(*type),
                                         f.offsets[i], f.problem.MutableData(key), {}});
      return static_cast<int>(variables.size()) - 1;
    }
    return -2;
  };
  FactorAssembly both, upper;
  ASSERT_TRUE(both.Setup(&f.problem, f.factors, lookup).ok());
  ASSERT_TRUE(upper.Setup(&f.problem, f.factors, lookup).ok());
  both.BuildPairs(true);
  upper.BuildPairs(false);
  both.UpdatePlusJacobians(&variables);
  DenseSink full(f.dimension, false), mirrored(f.dimension, true);
  Eigen::VectorXd gradient_both = Eigen::VectorXd::Zero(f.dimension);
  Eigen::VectorXd gradient_upper = Eigen::VectorXd::Zero(f.dimension);
  double cost_both = 0.0, cost_upper = 0.0, cost_only = 0.0;
  ASSERT_TRUE(both.Evaluate(variables, &cost_both, &gradient_both, full));
  ASSERT_TRUE(upper.Evaluate(variables, &cost_upper, &gradient_upper, mirrored));
  int pairs_without_gradient = 0;  // the cost alone
  ASSERT_TRUE(upper.Evaluate(variables, &cost_only, nullptr,
                             [&](const FactorAssembly::Pair&, const PlacedVariable&,
                                 const PlacedVariable&,
                                 const auto&) { ++pairs_without_gradient; }));
  EXPECT_EQ(pairs_without_gradient, 0);
  // The same products; a prior's JᵢᵀΛᵢⱼJⱼ and JⱼᵀΛⱼᵢJᵢ agree to rounding (SE(3)).
  EXPECT_LE((full.hessian() - mirrored.hessian()).norm(), 1e-14 * full.hessian().norm());
  if (!GetParam()) {
    EXPECT_EQ(full.hessian(), mirrored.hessian());
  }
  EXPECT_EQ(gradient_both, gradient_upper);
  EXPECT_EQ(cost_both, cost_upper);
  EXPECT_EQ(cost_both, cost_only);
  EXPECT_NEAR(cost_both, f.Cost(), 1e-12 * f.Cost());
  // A factor on a variable outside the system is named.
  FactorAssembly outside;
  const Status status = outside.Setup(
      &f.problem, f.factors, [&](Key key, const double** data, VariableType* type) {
        const int v = lookup(key, data, type);
        return key == f.keys[4] ? -2 : v;
      });
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("outside"), std::string::npos) << status.message();
}

// A residual that is not finite fails the evaluation, naming the factor's index.
TEST_P(FactorAssemblyTest, NonFiniteResidualFails) {
  Fixture f(GetParam());
  Eigen::VectorXd value = f.problem.Value(f.keys[2]);
  value[0] = std::numeric_limits<double>::quiet_NaN();
  f.problem.SetValue(f.keys[2], value);
  Eigen::VectorXd gradient = Eigen::VectorXd::Zero(f.dimension);
  const Status status = AddNormalEquations(f.problem, f.factors, f.Placement(), &gradient,
                                           [](int, int, const Eigen::MatrixXd&) {});
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find("cannot be evaluated"), std::string::npos)
      << status.message();
}

INSTANTIATE_TEST_SUITE_P(Manifolds, FactorAssemblyTest, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& info) {
                           return info.param ? std::string("SE3") : std::string("SE2");
                         });

}  // namespace
}  // namespace csslam
