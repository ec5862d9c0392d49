#include "datasets/tum_io.h"

#include <cmath>
#include <cstdio>
#include <fstream>

namespace csslam {

std::string TumLine(VariableType type, const TimedPose& timed) {
  const Eigen::VectorXd& p = timed.pose;
  double t[3] = {p[0], p[1], 0.0};
  double q[4] = {0.0, 0.0, 0.0, 1.0};  // x y z w
  if (type == VariableType::kPose2) {
    q[2] = std::sin(p[2] / 2.0);
    q[3] = std::cos(p[2] / 2.0);
  } else {
    t[2] = p[2];
    for (int i = 0; i < 4; ++i) q[i] = p[3 + i];
  }
  char line[256];
  std::snprintf(line, sizeof(line), "%.6f %.9g %.9g %.9g %.9g %.9g %.9g %.9g",
                timed.timestamp, t[0], t[1], t[2], q[0], q[1], q[2], q[3]);
  return line;
}

std::string TumText(VariableType type, const std::vector<TimedPose>& trajectory) {
  std::string text = "# timestamp tx ty tz qx qy qz qw\n";
  for (const TimedPose& pose : trajectory) text += TumLine(type, pose) + "\n";
  return text;
}

Status WriteTum(const std::string& path, VariableType type,
                const std::vector<TimedPose>& trajectory) {
  std::ofstream out(path);
  if (!out) return Status::Error("cannot open " + path + " for writing");
  out << TumText(type, trajectory);
  out.close();
  if (!out) return Status::Error("error writing " + path);
  return Status::Ok();
}

}  // namespace csslam
