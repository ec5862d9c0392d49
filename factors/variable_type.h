#ifndef CSSLAM_FACTORS_VARIABLE_TYPE_H_
#define CSSLAM_FACTORS_VARIABLE_TYPE_H_

namespace csslam {

// What a variable is. Values are stored in their ambient coordinates:
//   kPose2: [x, y, theta]                       tangent 3: [dx, dy, dtheta]
//   kPose3: [x, y, z, qx, qy, qz, qw] (unit q)  tangent 6: [dp, w] with
//           p ⊞ dp = p + dp and q ⊞ w = Exp(w) * q, w a rotation vector (rad)
//   kPoint3: [x, y, z] a landmark in the world frame, tangent 3 (Euclidean)
// The manifolds in factors/pose_manifolds.h implement exactly these (a point has
// none: it is plain Euclidean).
enum class VariableType { kPose2, kPose3, kPoint3 };

inline bool IsPose(VariableType type) { return type != VariableType::kPoint3; }

int AmbientSize(VariableType type);
int TangentSize(VariableType type);
const char* VariableTypeName(VariableType type);

}  // namespace csslam

#endif  // CSSLAM_FACTORS_VARIABLE_TYPE_H_
