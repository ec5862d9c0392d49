#ifndef CSSLAM_ESTIMATOR_LINEARIZED_MARGINAL_H_
#define CSSLAM_ESTIMATOR_LINEARIZED_MARGINAL_H_

#include <vector>

#include <Eigen/Core>

#include "datasets/pose_graph.h"

namespace csslam {

// A Gaussian marginal in tangent coordinates at a linearization point x̄, as a value
// type (what a summary carries): the cost it stands for is
//   ½ δᵀ Λ δ + gᵀ δ,   δ = x ⊟ x̄ (per block, each variable's manifold Minus),
// with Λ positive semi-definite. See docs/marginalization.md.
struct LinearizedMarginal {
  std::vector<Key> keys;                 // the variables, in block order
  std::vector<VariableType> types;       // per key
  Eigen::VectorXd linearization_point;   // concatenated ambient values x̄
  Eigen::MatrixXd information;           // Λ, tangent size squared
  Eigen::VectorXd gradient;              // g

  int TangentDimension() const { return static_cast<int>(gradient.size()); }
  bool empty() const { return keys.empty(); }
  // The ambient value of block i.
  Eigen::VectorXd Value(int i) const;
};

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_LINEARIZED_MARGINAL_H_
