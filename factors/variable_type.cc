#include "factors/variable_type.h"

#include <glog/logging.h>

namespace csslam {

int AmbientSize(VariableType type) {
  switch (type) {
    case VariableType::kPose2: return 3;
    case VariableType::kPose3: return 7;
    case VariableType::kPoint3: return 3;
  }
  LOG(FATAL) << "unknown variable type";
  return 0;
}

int TangentSize(VariableType type) {
  switch (type) {
    case VariableType::kPose2: return 3;
    case VariableType::kPose3: return 6;
    case VariableType::kPoint3: return 3;
  }
  LOG(FATAL) << "unknown variable type";
  return 0;
}

const char* VariableTypeName(VariableType type) {
  switch (type) {
    case VariableType::kPose2: return "SE2";
    case VariableType::kPose3: return "SE3";
    case VariableType::kPoint3: return "XYZ";
  }
  return "unknown";
}

}  // namespace csslam
