#include "datasets/value_bounds.h"

#include <cmath>
#include <cstdio>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>


namespace csslam {
namespace {

std::string Number(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.6g", v);
  return text;
}

}  // namespace

Status CheckCoordinateValues(const Eigen::VectorXd& v, const std::string& where) {
  for (int i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      return Status::Error(where + "[" + std::to_string(i) + "]: not a finite number");
    }
    if (std::abs(v[i]) > ValueBounds::kMaxAbsCoordinate) {
      return Status::Error(where + "[" + std::to_string(i) + "]: magnitude above " +
                           Number(ValueBounds::kMaxAbsCoordinate) + " (" + Number(v[i]) + ")");
    }
  }
  return Status::Ok();
}

Status CheckInformationValues(const Eigen::MatrixXd& information, const std::string& where) {
  if (!information.allFinite()) return Status::Error(where + ": not finite");
  if (information.size() == 0) return Status::Error(where + ": empty");
  const double scale = information.cwiseAbs().maxCoeff();
  if (scale > ValueBounds::kMaxAbsInformation) {
    return Status::Error(where + ": an entry of magnitude above " +
                         Number(ValueBounds::kMaxAbsInformation) + " (" + Number(scale) + ")");
  }
  if (!(scale > 0.0)) return Status::Error(where + ": all zero");
  if ((information - information.transpose()).cwiseAbs().maxCoeff() >
      ValueBounds::kSymmetryTolerance * scale) {
    return Status::Error(where + ": not symmetric");
  }
  const Eigen::MatrixXd symmetric = 0.5 * (information + information.transpose());
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(symmetric, Eigen::EigenvaluesOnly);
  const double smallest = eig.eigenvalues().minCoeff();
  const double largest = eig.eigenvalues().maxCoeff();
  // The server's Cholesky (factors/sqrt_information.h) must succeed too: test the
  // very matrix it will factor.
  if (eig.info() != Eigen::Success || !(largest > 0.0) ||
      !(smallest > ValueBounds::kMinRelativeEigenvalue * largest) ||
      Eigen::LLT<Eigen::MatrixXd>(information).info() != Eigen::Success) {
    return Status::Error(where + ": not positive definite (eigenvalues " + Number(smallest) +
                         " to " + Number(largest) + ")");
  }
  return Status::Ok();
}

Status CheckEdgeValues(const Edge& edge, const std::string& where) {
  Status s = CheckCoordinateValues(edge.measurement, where + ".measurement");
  if (s.ok()) s = CheckInformationValues(edge.information, where + ".information");
  if (s.ok()) s = CheckCoordinateValues(edge.sensor_offset, where + ".sensor_offset");
  if (s.ok()) s = CheckCoordinateValues(edge.intrinsics, where + ".intrinsics");
  return s;
}

}  // namespace csslam
