#ifndef CSSLAM_FACTORS_RELATIVE_POSE3_COST_H_
#define CSSLAM_FACTORS_RELATIVE_POSE3_COST_H_

#include <ceres/sized_cost_function.h>
#include <Eigen/Core>

namespace csslam {

// RelativePose3Error (factors/relative_pose_error.h) with its Jacobians written out.
// With the quaternions' coefficients as stored (x, y, z, w), M(q) v = q̄ v q (Eigen's
// rotation formula, as the functor evaluates it, unit or not) and D = q_m q̄_b q_a:
//   e = [ M(q_a) (p_b − p_a) − p_ab ;  2 vec(D) ],  r = U e,
//   ∂e_p/∂p_a = −M(q_a),  ∂e_p/∂p_b = M(q_a),  ∂e_p/∂q_a = the derivative of M(q) d,
//   ∂e_r/∂q_a = 2 vec-rows of L(q_m q̄_b),  ∂e_r/∂q_b = −2 vec-rows of L(q_m) R(q_a) on
//   the vector part (L, R: left and right quaternion products).
// These are the true ambient derivatives, off the unit sphere too (the tests compare
// them with automatic differentiation of the functor). Why not AutoDiffCostFunction:
// every window solve linearizes each of its hundreds of edges in every iteration,
// and 14-dimensional Jets through the functor cost many times these products.
// The residual is the functor's own formula, evaluated in doubles.
class RelativePose3Cost final : public ceres::SizedCostFunction<6, 7, 7> {
 public:
  RelativePose3Cost(const Eigen::Matrix<double, 7, 1>& measurement,
                    const Eigen::Matrix<double, 6, 6>& sqrt_information)
      : measurement_(measurement), sqrt_information_(sqrt_information) {}

  static ceres::CostFunction* Create(const Eigen::VectorXd& measurement,
                                     const Eigen::MatrixXd& information);

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override;

  // The residual and its Jacobians in Pose3Manifold's tangent coordinates,
  // ∂r/∂ε at x ⊞ ε = [p + ε_t, Exp(ε_r) q] (6 x 6 row-major each; either may be null),
  // in closed form for unit quaternions (R_a = R(q_a), d = p_b − p_a,
  // D = q_m q̄_b q_a, V = (D_w I + [D_v]×) R_aᵀ):
  //   ∂e/∂ε_a = [ −R_aᵀ  R_aᵀ[d]× ; 0  V ],  ∂e/∂ε_b = [ R_aᵀ  0 ; 0  −V ].
  // Equal to Evaluate's ambient Jacobians times the Plus Jacobians up to rounding on the
  // unit sphere (the window's poses: Plus keeps them unit). Why: the window solver
  // needs only these, and forming the ambient 6 x 7 pieces and their products with
  // the 7 x 6 Plus Jacobians was about a quarter of an SE(3) linearization.
  bool EvaluateTangent(const double* a, const double* b, double* residuals,
                       double* jacobian_a, double* jacobian_b) const;

 private:
  const Eigen::Matrix<double, 7, 1> measurement_;
  const Eigen::Matrix<double, 6, 6> sqrt_information_;
};

}  // namespace csslam

#endif  // CSSLAM_FACTORS_RELATIVE_POSE3_COST_H_
