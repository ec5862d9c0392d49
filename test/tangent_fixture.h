#ifndef CSSLAM_TEST_TANGENT_FIXTURE_H_
#define CSSLAM_TEST_TANGENT_FIXTURE_H_

// A problem whose free variables share one tangent layout, for checks by central
// differences: keys[0] is held constant (no columns), the others' tangent blocks follow
// in keys' order. A test fills problem, keys and factors, then calls LayOut().

#include <vector>

#include <Eigen/Core>

#include "estimator/graph_problem.h"
#include "estimator/linear/normal_equations.h"
#include "factors/pose_manifolds.h"

namespace csslam {

struct TangentFixture {
  GraphProblem problem;
  std::vector<Key> keys;  // every variable, keys[0] constant
  std::vector<FactorId> factors;
  std::vector<int> offsets;  // per key; -1 for the constant one
  int dimension = 0;

  // offsets and dimension from keys.
  void LayOut() {
    offsets.clear();
    dimension = 0;
    for (size_t i = 0; i < keys.size(); ++i) {
      offsets.push_back(i == 0 ? -1 : dimension);
      if (i > 0) dimension += TangentSize(problem.Type(keys[i]));
    }
  }
  TangentPlacement Placement() const {
    return [this](Key key) {
      for (size_t i = 0; i < keys.size(); ++i) {
        if (keys[i] == key) return offsets[i];
      }
      return -1;
    };
  }
  std::vector<Eigen::VectorXd> Values() const {
    std::vector<Eigen::VectorXd> values;
    for (const Key key : keys) values.push_back(problem.Value(key));
    return values;
  }
  // The free variables moved by ε (tangent, in offsets' layout) from `base`.
  void Set(const std::vector<Eigen::VectorXd>& base, const Eigen::VectorXd& epsilon) {
    for (size_t i = 1; i < keys.size(); ++i) {
      const VariableType type = problem.Type(keys[i]);
      Eigen::VectorXd value(AmbientSize(type));
      ManifoldPlus(type, base[i].data(), epsilon.data() + offsets[i], value.data());
      problem.SetValue(keys[i], value);
    }
  }
};

}  // namespace csslam

#endif  // CSSLAM_TEST_TANGENT_FIXTURE_H_
