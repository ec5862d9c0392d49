#include "estimator/prior_damping.h"

namespace csslam {

LinearizedMarginal DampedTowardPoint(const LinearizedMarginal& marginal, double relative) {
  LinearizedMarginal damped = marginal;
  if (!(relative > 0.0) || marginal.empty() || marginal.information.size() == 0) {
    return damped;
  }
  const double largest = marginal.information.diagonal().maxCoeff();
  if (!(largest > 0.0)) return damped;
  damped.information.diagonal().array() += relative * largest;
  return damped;
}

}  // namespace csslam
