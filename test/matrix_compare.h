#ifndef CSSLAM_TEST_MATRIX_COMPARE_H_
#define CSSLAM_TEST_MATRIX_COMPARE_H_

#include <algorithm>
#include <cstdio>
#include <limits>
#include <string>

#include <Eigen/Core>

namespace csslam {

// max|a − b| / max|b| (absolute when b vanishes); infinite when the shapes differ.
inline double RelativeError(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) {
    return std::numeric_limits<double>::infinity();
  }
  if (a.size() == 0) return 0.0;
  const double scale = std::max(b.cwiseAbs().maxCoeff(), 1e-300);
  return (a - b).cwiseAbs().maxCoeff() / scale;
}

// A number for failure messages.
inline std::string Format(double v) {
  char buffer[32];
  std::snprintf(buffer, sizeof(buffer), "%.3g", v);
  return buffer;
}

}  // namespace csslam

#endif  // CSSLAM_TEST_MATRIX_COMPARE_H_
