// Information sparsification (estimator/sparsification.h) against independent dense
// computations: Global Priors are the inverse marginal covariances ((Λ⁻¹)_ii)⁻¹; the
// Chow-Liu tree is a maximum mutual-information spanning tree (checked against
// Kruskal on pairwise Gaussian MIs computed here), its pieces sum to the information of
// the tree Gaussian that keeps Σ's diagonal and tree-edge blocks, and recover a
// tree-structured Λ exactly; the pieces' gradients add up to g and lie in their
// pieces' ranges; the cost functions of the pieces (MakeMarginalCost) add up to
// ½δᵀΛ_Sδ + gᵀδ + const; singular Λ gives finite PSD pieces; error paths.

#include "estimator/sparsification.h"

#include <ceres/cost_function.h>
#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <numeric>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "estimator/linearized_marginal.h"
#include "estimator/marginalization.h"
#include "factors/pose_manifolds.h"
#include "factors/variable_type.h"
#include "test/random_pose.h"
#include "test/matrix_compare.h"

namespace csslam {
namespace {

// ---------------------------------------------------------------------------------
// Helpers.

// The block layout of a list of types, computed here (not the code's).
struct Layout {
  std::vector<int> offset, size, ambient_offset, ambient_size;
  int tangent = 0, ambient = 0;
};

Layout MakeLayout(const std::vector<VariableType>& types) {
  Layout l;
  for (const VariableType t : types) {
    const int s = t == VariableType::kPose2 ? 3 : 6;
    const int a = t == VariableType::kPose2 ? 3 : 7;
    l.offset.push_back(l.tangent);
    l.size.push_back(s);
    l.ambient_offset.push_back(l.ambient);
    l.ambient_size.push_back(a);
    l.tangent += s;
    l.ambient += a;
  }
  return l;
}

Eigen::MatrixXd RandomMatrix(int rows, int cols, std::mt19937* rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  return Eigen::MatrixXd::NullaryExpr(rows, cols, [&] { return n(*rng); });
}

// A random dense, well-conditioned positive definite matrix with strong correlations.
Eigen::MatrixXd RandomPositiveDefinite(int n, std::mt19937* rng) {
  const Eigen::MatrixXd b = RandomMatrix(n, n, rng);
  return b * b.transpose() / n + 0.2 * Eigen::MatrixXd::Identity(n, n);
}

// A marginal over `types` with keys 100 + 7i, a random linearization point of the right
// ambient size (unit quaternions), information `lambda` and gradient `g`.
LinearizedMarginal MakeMarginal(const std::vector<VariableType>& types,
                                const Eigen::MatrixXd& lambda, const Eigen::VectorXd& g,
                                std::mt19937* rng) {
  const Layout l = MakeLayout(types);
  LinearizedMarginal m;
  m.types = types;
  m.linearization_point.resize(l.ambient);
  for (size_t i = 0; i < types.size(); ++i) {
    m.keys.push_back(100 + 7 * static_cast<Key>(i));
    m.linearization_point.segment(l.ambient_offset[i], l.ambient_size[i]) =
        RandomPose(types[i], rng, 5.0);
  }
  m.information = lambda;
  m.gradient = g;
  return m;
}

Eigen::MatrixXd Block(const Eigen::MatrixXd& m, const Layout& l, int i, int j) {
  return m.block(l.offset[i], l.offset[j], l.size[i], l.size[j]);
}

// Σ over blocks i and j, [[Σii Σij]; [Σji Σjj]].
Eigen::MatrixXd Joint(const Eigen::MatrixXd& sigma, const Layout& l, int i, int j) {
  const int si = l.size[i], sj = l.size[j];
  Eigen::MatrixXd joint(si + sj, si + sj);
  joint << Block(sigma, l, i, i), Block(sigma, l, i, j), Block(sigma, l, j, i),
      Block(sigma, l, j, j);
  return joint;
}

// log det of an SPD matrix from its Cholesky factor (not via .determinant()).
double LogDet(const Eigen::MatrixXd& spd) {
  Eigen::LLT<Eigen::MatrixXd> llt(spd);
  EXPECT_EQ(llt.info(), Eigen::Success);
  const Eigen::MatrixXd l = llt.matrixL();
  double s = 0.0;
  for (int i = 0; i < l.rows(); ++i) s += 2.0 * std::log(l(i, i));
  return s;
}

double MutualInformation(const Eigen::MatrixXd& sigma, const Layout& l, int i, int j) {
  return 0.5 * (LogDet(Block(sigma, l, i, i)) + LogDet(Block(sigma, l, j, j)) -
                LogDet(Joint(sigma, l, i, j)));
}

Eigen::MatrixXd DenseInverse(const Eigen::MatrixXd& m) {
  return m.fullPivLu().inverse();
}

// Union-find with path halving.
struct UnionFind {
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int Find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  bool Union(int a, int b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return false;
    parent[a] = b;
    return true;
  }
  std::vector<int> parent;
};

// Kruskal: the total weight of a maximum spanning tree of the complete graph on
// `n` nodes with weights w(i, j).
double MaximumSpanningTreeWeight(const std::vector<std::vector<double>>& w) {
  const int n = static_cast<int>(w.size());
  std::vector<std::pair<int, int>> edges;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) edges.emplace_back(i, j);
  std::sort(edges.begin(), edges.end(), [&](const auto& a, const auto& b) {
    return w[a.first][a.second] > w[b.first][b.second];
  });
  UnionFind uf(n);
  double total = 0.0;
  int used = 0;
  for (const auto& e : edges) {
    if (uf.Union(e.first, e.second)) {
      total += w[e.first][e.second];
      ++used;
    }
  }
  EXPECT_EQ(used, n - 1);
  return total;
}

// The pieces' informations and gradients scattered into the full marginal's tangent
// coordinates by key; also checks that every piece's keys, types and linearization
// point are those of the marginal's blocks.
void Scatter(const LinearizedMarginal& m, const std::vector<LinearizedMarginal>& pieces,
             Eigen::MatrixXd* information, Eigen::VectorXd* gradient) {
  const Layout l = MakeLayout(m.types);
  std::map<Key, int> index;
  for (size_t i = 0; i < m.keys.size(); ++i) index[m.keys[i]] = static_cast<int>(i);
  information->setZero(l.tangent, l.tangent);
  gradient->setZero(l.tangent);
  for (const LinearizedMarginal& p : pieces) {
    const Layout pl = MakeLayout(p.types);
    ASSERT_EQ(p.keys.size(), p.types.size());
    ASSERT_EQ(p.information.rows(), pl.tangent);
    ASSERT_EQ(p.information.cols(), pl.tangent);
    ASSERT_EQ(p.gradient.size(), pl.tangent);
    ASSERT_EQ(p.linearization_point.size(), pl.ambient);
    for (size_t a = 0; a < p.keys.size(); ++a) {
      ASSERT_TRUE(index.count(p.keys[a])) << "piece key " << p.keys[a];
      const int i = index[p.keys[a]];
      EXPECT_EQ(p.types[a], m.types[i]);
      EXPECT_EQ(p.linearization_point.segment(pl.ambient_offset[a], pl.ambient_size[a]),
                m.linearization_point.segment(l.ambient_offset[i], l.ambient_size[i]));
      gradient->segment(l.offset[i], l.size[i]) += p.gradient.segment(pl.offset[a], pl.size[a]);
      for (size_t b = 0; b < p.keys.size(); ++b) {
        const int j = index[p.keys[b]];
        information->block(l.offset[i], l.offset[j], l.size[i], l.size[j]) +=
            p.information.block(pl.offset[a], pl.offset[b], pl.size[a], pl.size[b]);
      }
    }
  }
}

// Whether `edges` (num_blocks − 1 of them, over 0..num_blocks−1) form a spanning tree.
bool IsSpanningTree(int num_blocks, const std::vector<std::pair<int, int>>& edges) {
  if (static_cast<int>(edges.size()) != num_blocks - 1) return false;
  UnionFind uf(num_blocks);
  for (const auto& e : edges) {
    if (e.first < 0 || e.first >= num_blocks || e.second < 0 || e.second >= num_blocks)
      return false;
    if (!uf.Union(e.first, e.second)) return false;  // a cycle
  }
  return true;
}

std::vector<VariableType> Repeat(VariableType t, int n) {
  return std::vector<VariableType>(n, t);
}

SparsificationOptions Exact() {
  SparsificationOptions o;
  o.relative_regularization = 0.0;
  return o;
}

struct Case {
  const char* name;
  std::vector<VariableType> types;
};

std::vector<Case> Cases() {
  return {{"se2x6", Repeat(VariableType::kPose2, 6)},
          {"se3x4", Repeat(VariableType::kPose3, 4)},
          {"mixed",
           {VariableType::kPose3, VariableType::kPose2, VariableType::kPose2,
            VariableType::kPose3, VariableType::kPose2}},
          {"se2x9", Repeat(VariableType::kPose2, 9)}};
}

// ---------------------------------------------------------------------------------
// 1. Global Priors.

TEST(GlobalPriorsTest, PiecesAreInverseMarginalCovariances) {
  for (const Case& c : Cases()) {
    for (unsigned seed = 1; seed <= 3; ++seed) {
      SCOPED_TRACE(std::string(c.name) + " seed " + std::to_string(seed));
      std::mt19937 rng(seed);
      const Layout l = MakeLayout(c.types);
      const Eigen::MatrixXd lambda = RandomPositiveDefinite(l.tangent, &rng);
      const Eigen::VectorXd g = RandomMatrix(l.tangent, 1, &rng);
      const LinearizedMarginal m = MakeMarginal(c.types, lambda, g, &rng);
      const Eigen::MatrixXd sigma = DenseInverse(lambda);

      std::vector<LinearizedMarginal> pieces;
      SparsificationSummary summary;
      summary.root = 42;
      summary.tree_edges.emplace_back(1, 2);
      ASSERT_TRUE(Sparsify(m, SparsificationMethod::kGlobalPriors, Exact(), &pieces,
                           &summary).ok());
      EXPECT_TRUE(summary.tree_edges.empty());
      ASSERT_EQ(pieces.size(), c.types.size());
      for (size_t i = 0; i < pieces.size(); ++i) {
        const LinearizedMarginal& p = pieces[i];
        ASSERT_EQ(p.keys.size(), 1u);
        EXPECT_EQ(p.keys[0], m.keys[i]);
        ASSERT_EQ(p.types.size(), 1u);
        EXPECT_EQ(p.types[0], m.types[i]);
        EXPECT_EQ(p.linearization_point,
                  m.linearization_point.segment(l.ambient_offset[i], l.ambient_size[i]));
        const Eigen::MatrixXd expected = DenseInverse(Block(sigma, l, i, i));
        EXPECT_LT(RelativeError(p.information, expected), 1e-9)
            << "block " << i << ": " << Format(RelativeError(p.information, expected));
        EXPECT_EQ(p.gradient, g.segment(l.offset[i], l.size[i]));
      }
    }
  }
}

// With the default ε, the pieces are those of the regularized Σ = (Λ + ε s I)⁻¹,
// s = max|diag Λ|, and within O(ε cond) of the exact ones.
TEST(GlobalPriorsTest, DefaultRegularizationIsTheDocumentedShift) {
  std::mt19937 rng(11);
  const std::vector<VariableType> types = Repeat(VariableType::kPose3, 4);
  const Layout l = MakeLayout(types);
  const Eigen::MatrixXd lambda = RandomPositiveDefinite(l.tangent, &rng);
  const Eigen::VectorXd g = RandomMatrix(l.tangent, 1, &rng);
  const LinearizedMarginal m = MakeMarginal(types, lambda, g, &rng);
  const SparsificationOptions options;
  const double s = lambda.diagonal().cwiseAbs().maxCoeff();
  const Eigen::MatrixXd sigma = DenseInverse(
      lambda + options.relative_regularization * s *
                   Eigen::MatrixXd::Identity(l.tangent, l.tangent));
  std::vector<LinearizedMarginal> pieces;
  ASSERT_TRUE(Sparsify(m, SparsificationMethod::kGlobalPriors, options, &pieces).ok());
  ASSERT_EQ(pieces.size(), 4u);
  for (int i = 0; i < 4; ++i) {
    EXPECT_LT(RelativeError(pieces[i].information, DenseInverse(Block(sigma, l, i, i))),
              1e-10);
  }
}

// ---------------------------------------------------------------------------------
// 2. Chow-Liu tree.

TEST(ChowLiuTest, ReturnsMaximumMutualInformationSpanningTree) {
  for (const Case& c : Cases()) {
    for (unsigned seed = 1; seed <= 5; ++seed) {
      SCOPED_TRACE(std::string(c.name) + " seed " + std::to_string(seed));
      std::mt19937 rng(100 + seed);
      const Layout l = MakeLayout(c.types);
      const int nb = static_cast<int>(c.types.size());
      const Eigen::MatrixXd lambda = RandomPositiveDefinite(l.tangent, &rng);
      const Eigen::VectorXd g = RandomMatrix(l.tangent, 1, &rng);
      const LinearizedMarginal m = MakeMarginal(c.types, lambda, g, &rng);
      const Eigen::MatrixXd sigma = DenseInverse(lambda);

      std::vector<LinearizedMarginal> pieces;
      SparsificationSummary summary;
      ASSERT_TRUE(Sparsify(m, SparsificationMethod::kChowLiuTree, Exact(), &pieces,
                           &summary).ok());
      ASSERT_TRUE(IsSpanningTree(nb, summary.tree_edges));
      EXPECT_EQ(summary.root, 0);

      // Rooted: every block but the root is the child of exactly one edge, and each
      // parent was reached (is the root or an earlier child) before its children.
      std::set<int> reached = {summary.root};
      for (const auto& e : summary.tree_edges) {
        EXPECT_TRUE(reached.count(e.first)) << e.first << "->" << e.second;
        EXPECT_FALSE(reached.count(e.second)) << e.first << "->" << e.second;
        reached.insert(e.second);
      }

      std::vector<std::vector<double>> mi(nb, std::vector<double>(nb, 0.0));
      for (int i = 0; i < nb; ++i)
        for (int j = 0; j < nb; ++j)
          if (i != j) mi[i][j] = MutualInformation(sigma, l, i, j);
      double tree_mi = 0.0;
      for (const auto& e : summary.tree_edges) tree_mi += mi[e.first][e.second];
      const double best = MaximumSpanningTreeWeight(mi);
      EXPECT_NEAR(tree_mi, best, 1e-9 * std::max(1.0, best));
      EXPECT_GT(best, 0.0);

      // Piece layout: root piece, then one (parent, child) piece per edge in order.
      ASSERT_EQ(pieces.size(), static_cast<size_t>(nb));
      ASSERT_EQ(pieces[0].keys, std::vector<Key>{m.keys[summary.root]});
      for (size_t k = 0; k < summary.tree_edges.size(); ++k) {
        const auto& e = summary.tree_edges[k];
        EXPECT_EQ(pieces[k + 1].keys, (std::vector<Key>{m.keys[e.first], m.keys[e.second]}));
        EXPECT_EQ(pieces[k + 1].types,
                  (std::vector<VariableType>{m.types[e.first], m.types[e.second]}));
      }
    }
  }
}

TEST(ChowLiuTest, TreeGaussianKeepsDiagonalAndEdgeMarginals) {
  for (const Case& c : Cases()) {
    for (unsigned seed = 1; seed <= 5; ++seed) {
      SCOPED_TRACE(std::string(c.name) + " seed " + std::to_string(seed));
      std::mt19937 rng(200 + seed);
      const Layout l = MakeLayout(c.types);
      const int nb = static_cast<int>(c.types.size());
      const Eigen::MatrixXd lambda = RandomPositiveDefinite(l.tangent, &rng);
      const Eigen::VectorXd g = RandomMatrix(l.tangent, 1, &rng);
      const LinearizedMarginal m = MakeMarginal(c.types, lambda, g, &rng);
      const Eigen::MatrixXd sigma = DenseInverse(lambda);

      std::vector<LinearizedMarginal> pieces;
      SparsificationSummary summary;
      ASSERT_TRUE(Sparsify(m, SparsificationMethod::kChowLiuTree, Exact(), &pieces,
                           &summary).ok());
      Eigen::MatrixXd lambda_t;
      Eigen::VectorXd g_t;
      Scatter(m, pieces, &lambda_t, &g_t);

      // Λ_T is tree-structured: zero off the diagonal blocks and the tree edges.
      std::set<std::pair<int, int>> edges;
      for (const auto& e : summary.tree_edges) {
        edges.insert(e);
        edges.emplace(e.second, e.first);
      }
      for (int i = 0; i < nb; ++i) {
        for (int j = 0; j < nb; ++j) {
          if (i != j && !edges.count({i, j})) {
            EXPECT_EQ(Block(lambda_t, l, i, j).cwiseAbs().maxCoeff(), 0.0);
          }
        }
      }

      const Eigen::MatrixXd sigma_t = DenseInverse(lambda_t);
      for (int i = 0; i < nb; ++i) {
        const double e = RelativeError(Block(sigma_t, l, i, i), Block(sigma, l, i, i));
        EXPECT_LT(e, 1e-8) << "diagonal block " << i << ": " << Format(e);
      }
      for (const auto& edge : summary.tree_edges) {
        const int p = edge.first, ch = edge.second;
        const double e = RelativeError(Block(sigma_t, l, p, ch), Block(sigma, l, p, ch));
        EXPECT_LT(e, 1e-8) << "edge " << p << "-" << ch << ": " << Format(e);
      }
      // Σ_T is not Σ (a dense Σ is not tree-structured): something was dropped.
      EXPECT_GT(RelativeError(sigma_t, sigma), 1e-3);
    }
  }
}

// A tree-structured Λ (nonzero off-diagonal blocks only on the edges of a tree) is its
// own Chow-Liu tree: the pieces add up to Λ.
TEST(ChowLiuTest, TreeStructuredInformationIsRecoveredExactly) {
  for (const Case& c : Cases()) {
    for (const bool chain : {true, false}) {
      for (unsigned seed = 1; seed <= 4; ++seed) {
        SCOPED_TRACE(std::string(c.name) + (chain ? " chain" : " tree") + " seed " +
                     std::to_string(seed));
        std::mt19937 rng(300 + seed);
        const Layout l = MakeLayout(c.types);
        const int nb = static_cast<int>(c.types.size());
        // The true tree on a random permutation of the blocks.
        std::vector<int> perm(nb);
        std::iota(perm.begin(), perm.end(), 0);
        std::shuffle(perm.begin(), perm.end(), rng);
        std::set<std::pair<int, int>> true_edges;
        for (int k = 1; k < nb; ++k) {
          const int parent = chain ? perm[k - 1]
                                   : perm[std::uniform_int_distribution<int>(0, k - 1)(rng)];
          true_edges.emplace(std::min(parent, perm[k]), std::max(parent, perm[k]));
        }
        // Λ = Σ_edges J_eᵀ J_e + Σ_i D_i (each a PSD term on its blocks): PD and
        // tree-structured.
        Eigen::MatrixXd lambda = Eigen::MatrixXd::Zero(l.tangent, l.tangent);
        for (int i = 0; i < nb; ++i) {
          const Eigen::MatrixXd d = RandomMatrix(l.size[i], l.size[i], &rng);
          lambda.block(l.offset[i], l.offset[i], l.size[i], l.size[i]) +=
              0.3 * d * d.transpose() +
              0.1 * Eigen::MatrixXd::Identity(l.size[i], l.size[i]);
        }
        for (const auto& e : true_edges) {
          const int i = e.first, j = e.second, si = l.size[i], sj = l.size[j];
          const Eigen::MatrixXd ji = RandomMatrix(si + sj, si, &rng);
          const Eigen::MatrixXd jj = RandomMatrix(si + sj, sj, &rng);
          lambda.block(l.offset[i], l.offset[i], si, si) += ji.transpose() * ji;
          lambda.block(l.offset[j], l.offset[j], sj, sj) += jj.transpose() * jj;
          lambda.block(l.offset[i], l.offset[j], si, sj) += ji.transpose() * jj;
          lambda.block(l.offset[j], l.offset[i], sj, si) += jj.transpose() * ji;
        }
        const Eigen::VectorXd g = RandomMatrix(l.tangent, 1, &rng);
        const LinearizedMarginal m = MakeMarginal(c.types, lambda, g, &rng);

        std::vector<LinearizedMarginal> pieces;
        SparsificationSummary summary;
        ASSERT_TRUE(Sparsify(m, SparsificationMethod::kChowLiuTree, Exact(), &pieces,
                             &summary).ok());
        std::set<std::pair<int, int>> found;
        for (const auto& e : summary.tree_edges)
          found.emplace(std::min(e.first, e.second), std::max(e.first, e.second));
        EXPECT_EQ(found, true_edges);
        Eigen::MatrixXd lambda_s;
        Eigen::VectorXd g_s;
        Scatter(m, pieces, &lambda_s, &g_s);
        const double e = RelativeError(lambda_s, lambda);
        EXPECT_LT(e, 1e-9) << Format(e);
        EXPECT_LT(RelativeError(g_s, g), 1e-12);
      }
    }
  }
}

// The gradients add up to g, and each lies in its piece's range, so the square root
// of every piece is lossless.
TEST(SparsifyTest, GradientsAddUpToGAndLieInTheirPiecesRange) {
  for (const SparsificationMethod method :
       {SparsificationMethod::kGlobalPriors, SparsificationMethod::kChowLiuTree}) {
    for (const Case& c : Cases()) {
      for (unsigned seed = 1; seed <= 3; ++seed) {
        SCOPED_TRACE(std::string(c.name) + " seed " + std::to_string(seed) +
                     (method == SparsificationMethod::kGlobalPriors ? " gp" : " clt"));
        std::mt19937 rng(400 + seed);
        const Layout l = MakeLayout(c.types);
        const Eigen::MatrixXd lambda = RandomPositiveDefinite(l.tangent, &rng);
        const Eigen::VectorXd g = 3.0 * RandomMatrix(l.tangent, 1, &rng);
        const LinearizedMarginal m = MakeMarginal(c.types, lambda, g, &rng);
        std::vector<LinearizedMarginal> pieces;
        ASSERT_TRUE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
        Eigen::MatrixXd lambda_s;
        Eigen::VectorXd g_s;
        Scatter(m, pieces, &lambda_s, &g_s);
        EXPECT_LT(RelativeError(g_s, g), 1e-12) << Format(RelativeError(g_s, g));
        for (size_t k = 0; k < pieces.size(); ++k) {
          const LinearizedMarginal& p = pieces[k];
          EXPECT_LT(RelativeError(p.information, p.information.transpose()), 1e-15);
          Eigen::MatrixXd r;
          Eigen::VectorXd r0;
          ASSERT_TRUE(SquareRootOfMarginal(p, 1e-12, &r, &r0)) << "piece " << k;
          EXPECT_EQ(r.cols(), p.TangentDimension());
          // Unary pieces are full rank; an edge piece's rank is its child's size.
          const int expected_rank =
              p.keys.size() == 1 ? p.TangentDimension() : TangentSize(p.types[1]);
          EXPECT_EQ(r.rows(), expected_rank) << "piece " << k;
          const double e_info = RelativeError(r.transpose() * r, p.information);
          const double e_grad = RelativeError(r.transpose() * r0, p.gradient);
          EXPECT_LT(e_info, 1e-10) << "piece " << k << ": " << Format(e_info);
          EXPECT_LT(e_grad, 1e-10) << "piece " << k << ": " << Format(e_grad);
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------
// 3. The cost functions of the pieces add up to ½δᵀΛ_Sδ + gᵀδ + const.

// ½‖r‖² summed over the cost functions of `pieces`, each evaluated at its blocks of x.
double PiecesCost(const LinearizedMarginal& m,
                  const std::vector<std::unique_ptr<ceres::CostFunction>>& costs,
                  const std::vector<LinearizedMarginal>& pieces, const Eigen::VectorXd& x) {
  const Layout l = MakeLayout(m.types);
  std::map<Key, int> index;
  for (size_t i = 0; i < m.keys.size(); ++i) index[m.keys[i]] = static_cast<int>(i);
  double total = 0.0;
  for (size_t k = 0; k < pieces.size(); ++k) {
    std::vector<const double*> parameters;
    for (const Key key : pieces[k].keys)
      parameters.push_back(x.data() + l.ambient_offset[index.at(key)]);
    Eigen::VectorXd residuals(costs[k]->num_residuals());
    EXPECT_TRUE(costs[k]->Evaluate(parameters.data(), residuals.data(), nullptr));
    total += 0.5 * residuals.squaredNorm();
  }
  return total;
}

TEST(SparsifyTest, CostOfPiecesIsTheQuadraticOfTheirSum) {
  for (const SparsificationMethod method :
       {SparsificationMethod::kGlobalPriors, SparsificationMethod::kChowLiuTree}) {
    for (const Case& c : Cases()) {
      for (unsigned seed = 1; seed <= 2; ++seed) {
        SCOPED_TRACE(std::string(c.name) + " seed " + std::to_string(seed) +
                     (method == SparsificationMethod::kGlobalPriors ? " gp" : " clt"));
        std::mt19937 rng(500 + seed);
        const Layout l = MakeLayout(c.types);
        const Eigen::MatrixXd lambda = RandomPositiveDefinite(l.tangent, &rng);
        const Eigen::VectorXd g = RandomMatrix(l.tangent, 1, &rng);
        const LinearizedMarginal m = MakeMarginal(c.types, lambda, g, &rng);
        std::vector<LinearizedMarginal> pieces;
        ASSERT_TRUE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
        Eigen::MatrixXd lambda_s;
        Eigen::VectorXd g_s;
        Scatter(m, pieces, &lambda_s, &g_s);
        std::vector<std::unique_ptr<ceres::CostFunction>> costs;
        for (const LinearizedMarginal& p : pieces) {
          costs.emplace_back(MakeMarginalCost(p, 1e-12));
          ASSERT_NE(costs.back(), nullptr);
        }
        const double constant = PiecesCost(m, costs, pieces, m.linearization_point);
        for (const double norm : {0.0, 1e-3, 0.05, 0.3}) {
          for (int trial = 0; trial < 3; ++trial) {
            Eigen::VectorXd delta = RandomMatrix(l.tangent, 1, &rng);
            delta *= norm / std::max(delta.norm(), 1e-300);
            Eigen::VectorXd x(l.ambient);
            for (size_t i = 0; i < c.types.size(); ++i) {
              ManifoldPlus(c.types[i], m.linearization_point.data() + l.ambient_offset[i],
                           delta.data() + l.offset[i], x.data() + l.ambient_offset[i]);
            }
            const double quadratic = 0.5 * delta.dot(lambda_s * delta);
            const double linear = g.dot(delta);
            const double actual = PiecesCost(m, costs, pieces, x) - constant;
            const double tolerance =
                1e-8 * (std::abs(quadratic) + std::abs(linear)) + 1e-13 * constant;
            EXPECT_NEAR(actual, quadratic + linear, tolerance) << "|δ| = " << norm;
          }
        }
      }
    }
  }
}

// ---------------------------------------------------------------------------------
// 4. Singular Λ.

void ExpectFinitePsdPieces(const LinearizedMarginal& m, const char* label) {
  for (const SparsificationMethod method :
       {SparsificationMethod::kGlobalPriors, SparsificationMethod::kChowLiuTree}) {
    SCOPED_TRACE(std::string(label) +
                 (method == SparsificationMethod::kGlobalPriors ? " gp" : " clt"));
    std::vector<LinearizedMarginal> pieces;
    SparsificationSummary summary;
    const Status status = Sparsify(m, method, SparsificationOptions(), &pieces, &summary);
    ASSERT_TRUE(status.ok()) << status.message();
    ASSERT_EQ(pieces.size(), m.keys.size());
    if (method == SparsificationMethod::kChowLiuTree) {
      EXPECT_TRUE(IsSpanningTree(static_cast<int>(m.keys.size()), summary.tree_edges));
    }
    for (size_t k = 0; k < pieces.size(); ++k) {
      EXPECT_TRUE(pieces[k].information.allFinite()) << "piece " << k;
      EXPECT_TRUE(pieces[k].gradient.allFinite()) << "piece " << k;
      EXPECT_TRUE(IsPositiveSemiDefinite(pieces[k].information, 1e-9)) << "piece " << k;
    }
    Eigen::MatrixXd lambda_s;
    Eigen::VectorXd g_s;
    Scatter(m, pieces, &lambda_s, &g_s);
    EXPECT_LT(RelativeError(g_s, m.gradient), 1e-10);
    EXPECT_TRUE(IsPositiveSemiDefinite(lambda_s, 1e-9));
  }
}

TEST(SparsifyTest, SingularInformationGivesFinitePsdPieces) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    std::mt19937 rng(600 + seed);
    // Rank deficient by 3 in SE(2) and by 6 in SE(3): Λ = AAᵀ, A n×(n−d), g ∈ range.
    for (const auto& [type, deficiency] :
         {std::make_pair(VariableType::kPose2, 3), std::make_pair(VariableType::kPose3, 6)}) {
      const std::vector<VariableType> types = Repeat(type, type == VariableType::kPose2 ? 6 : 4);
      const Layout l = MakeLayout(types);
      const Eigen::MatrixXd a = RandomMatrix(l.tangent, l.tangent - deficiency, &rng);
      const Eigen::MatrixXd lambda = a * a.transpose();
      const Eigen::VectorXd g = a * RandomMatrix(l.tangent - deficiency, 1, &rng);
      ExpectFinitePsdPieces(MakeMarginal(types, lambda, g, &rng),
                            type == VariableType::kPose2 ? "random null, se2"
                                                         : "random null, se3");
    }
    // The rigid motions of SE(2) as the null space (a spatial summary's Λ):
    // δ_i = [a_x − ω y_i, a_y + ω x_i, ω].
    {
      const std::vector<VariableType> types = Repeat(VariableType::kPose2, 6);
      const Layout l = MakeLayout(types);
      LinearizedMarginal m = MakeMarginal(types, Eigen::MatrixXd(), Eigen::VectorXd(), &rng);
      Eigen::MatrixXd n(l.tangent, 3);
      for (int i = 0; i < 6; ++i) {
        const double x = m.linearization_point[3 * i], y = m.linearization_point[3 * i + 1];
        n.block(3 * i, 0, 3, 3) << 1, 0, -y, 0, 1, x, 0, 0, 1;
      }
      const Eigen::MatrixXd projector =
          Eigen::MatrixXd::Identity(l.tangent, l.tangent) -
          n * (n.transpose() * n).inverse() * n.transpose();
      const Eigen::MatrixXd dense = RandomPositiveDefinite(l.tangent, &rng);
      m.information = projector * dense * projector;
      m.information = 0.5 * (m.information + m.information.transpose()).eval();
      m.gradient = m.information * RandomMatrix(l.tangent, 1, &rng);
      ExpectFinitePsdPieces(m, "rigid-motion null, se2");
    }
  }
}

// ---------------------------------------------------------------------------------
// 5. Error paths and the empty marginal.

TEST(SparsifyTest, EmptyMarginalGivesNoPieces) {
  for (const SparsificationMethod method :
       {SparsificationMethod::kGlobalPriors, SparsificationMethod::kChowLiuTree}) {
    LinearizedMarginal empty;
    std::vector<LinearizedMarginal> pieces(3);  // cleared
    SparsificationSummary summary;
    summary.tree_edges.emplace_back(0, 1);
    summary.root = 5;
    ASSERT_TRUE(Sparsify(empty, method, SparsificationOptions(), &pieces, &summary).ok());
    EXPECT_TRUE(pieces.empty());
    EXPECT_TRUE(summary.tree_edges.empty());
    EXPECT_EQ(summary.root, -1);
  }
}

TEST(SparsifyTest, SingleBlockChowLiuIsItsMarginal) {
  std::mt19937 rng(7);
  const std::vector<VariableType> types = {VariableType::kPose3};
  const Eigen::MatrixXd lambda = RandomPositiveDefinite(6, &rng);
  const Eigen::VectorXd g = RandomMatrix(6, 1, &rng);
  const LinearizedMarginal m = MakeMarginal(types, lambda, g, &rng);
  std::vector<LinearizedMarginal> pieces;
  SparsificationSummary summary;
  ASSERT_TRUE(Sparsify(m, SparsificationMethod::kChowLiuTree, Exact(), &pieces, &summary).ok());
  EXPECT_TRUE(summary.tree_edges.empty());
  EXPECT_EQ(summary.root, 0);
  ASSERT_EQ(pieces.size(), 1u);
  EXPECT_LT(RelativeError(pieces[0].information, lambda), 1e-12);
  EXPECT_EQ(pieces[0].gradient, g);
}

TEST(SparsifyTest, MismatchedSizesAreErrors) {
  std::mt19937 rng(8);
  const std::vector<VariableType> types = Repeat(VariableType::kPose2, 3);
  const Eigen::MatrixXd lambda = RandomPositiveDefinite(9, &rng);
  const Eigen::VectorXd g = RandomMatrix(9, 1, &rng);
  for (const SparsificationMethod method :
       {SparsificationMethod::kGlobalPriors, SparsificationMethod::kChowLiuTree}) {
    std::vector<LinearizedMarginal> pieces;
    {
      LinearizedMarginal m = MakeMarginal(types, lambda, g, &rng);
      m.gradient = RandomMatrix(8, 1, &rng);  // information 9×9, gradient 8
      EXPECT_FALSE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
      EXPECT_TRUE(pieces.empty());
    }
    {
      LinearizedMarginal m = MakeMarginal(types, lambda, g, &rng);
      m.information = lambda.topLeftCorner(8, 8);  // information 8×8, gradient 9
      EXPECT_FALSE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
      EXPECT_TRUE(pieces.empty());
    }
    {
      LinearizedMarginal m = MakeMarginal(types, lambda, g, &rng);
      m.information = lambda.leftCols(8);  // not square
      EXPECT_FALSE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
      EXPECT_TRUE(pieces.empty());
    }
    {
      // Indefinite information.
      LinearizedMarginal m = MakeMarginal(types, -lambda, g, &rng);
      EXPECT_FALSE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
      EXPECT_TRUE(pieces.empty());
    }
  }
}

// No information at all (an all-zero Λ, e.g. a history that only reaches the
// separators through constant variables): nothing to send, and no crash.
TEST(SparsifyTest, ZeroInformationGivesNoPieces) {
  std::mt19937 rng(9);
  const std::vector<VariableType> types = Repeat(VariableType::kPose2, 4);
  for (const SparsificationMethod method :
       {SparsificationMethod::kGlobalPriors, SparsificationMethod::kChowLiuTree}) {
    std::vector<LinearizedMarginal> pieces;
    const LinearizedMarginal m = MakeMarginal(types, Eigen::MatrixXd::Zero(12, 12),
                                              Eigen::VectorXd::Zero(12), &rng);
    EXPECT_TRUE(Sparsify(m, method, SparsificationOptions(), &pieces).ok());
    EXPECT_TRUE(pieces.empty());
  }
}

TEST(SparsifyTest, NonFiniteOrInconsistentMarginalsAreErrors) {
  std::mt19937 rng(10);
  const std::vector<VariableType> types = Repeat(VariableType::kPose2, 3);
  const Eigen::MatrixXd lambda = RandomPositiveDefinite(9, &rng);
  const Eigen::VectorXd g = RandomMatrix(9, 1, &rng);
  std::vector<LinearizedMarginal> pieces;
  LinearizedMarginal m = MakeMarginal(types, lambda, g, &rng);
  m.information(2, 2) = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(Sparsify(m, SparsificationMethod::kChowLiuTree, SparsificationOptions(),
                        &pieces).ok());
  m = MakeMarginal(types, lambda, g, &rng);
  m.types.pop_back();
  EXPECT_FALSE(Sparsify(m, SparsificationMethod::kGlobalPriors, SparsificationOptions(),
                        &pieces).ok());
}

}  // namespace
}  // namespace csslam
