#ifndef CSSLAM_DATASETS_TUM_IO_H_
#define CSSLAM_DATASETS_TUM_IO_H_

#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "base/status.h"
#include "factors/variable_type.h"

namespace csslam {

// A trajectory in the TUM format ("timestamp tx ty tz qx qy qz qw" per line), which
// standard evaluation tools (evo, the TUM scripts) read. SE(2) poses are written in
// the plane z = 0 with a rotation about z.
struct TimedPose {
  double timestamp = 0.0;
  Eigen::VectorXd pose;
};
std::string TumLine(VariableType type, const TimedPose& pose);
// The whole file: a header comment and one line per pose.
std::string TumText(VariableType type, const std::vector<TimedPose>& trajectory);
Status WriteTum(const std::string& path, VariableType type,
                const std::vector<TimedPose>& trajectory);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_TUM_IO_H_
