#ifndef CSSLAM_DATASETS_VALUE_BOUNDS_H_
#define CSSLAM_DATASETS_VALUE_BOUNDS_H_

#include <string>

#include <Eigen/Core>

#include "datasets/pose_graph.h"
#include "base/status.h"

namespace csslam {

// The one set of bounds on a pose graph's numbers, checked by one set of functions
// that the g2o reader (what a file may hold), the server's step validator (what the
// link accepts) and the device (the edges and values a summary or package brings) all
// call: a file the reader takes is a stream the server takes. Far beyond any real data, they keep the solvers'
// squares finite and the server's Cholesky of every information matrix sound.
struct ValueBounds {
  // |x| of any coordinate (values, measurements, sensor offsets, intrinsics): a
  // million kilometres in metres.
  static constexpr double kMaxAbsCoordinate = 1e9;
  static constexpr double kMaxAbsInformation = 1e18;  ///< |Ω(i, j)|
  // Ω symmetric within this times its largest entry.
  static constexpr double kSymmetryTolerance = 1e-9;
  // Ω's smallest eigenvalue above this times its largest (factors/sqrt_information.h).
  static constexpr double kMinRelativeEigenvalue = 1e-12;
};

// Ok, or why not (naming `where` and the index): every number finite and within
// kMaxAbsCoordinate.
Status CheckCoordinateValues(const Eigen::VectorXd& v, const std::string& where);
// Ok, or why not: finite, entries within kMaxAbsInformation, not all zero, symmetric,
// positive definite (as above, and its Cholesky succeeds).
Status CheckInformationValues(const Eigen::MatrixXd& information, const std::string& where);
// An edge's numbers: measurement, information, sensor offset and intrinsics (their
// sizes are the caller's to check). `where` names the edge.
Status CheckEdgeValues(const Edge& edge, const std::string& where);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_VALUE_BOUNDS_H_
