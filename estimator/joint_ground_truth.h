#ifndef CSSLAM_ESTIMATOR_JOINT_GROUND_TRUTH_H_
#define CSSLAM_ESTIMATOR_JOINT_GROUND_TRUTH_H_

#include <vector>

#include "base/status.h"
#include "datasets/multi_device.h"
#include "estimator/pseudo_ground_truth.h"

namespace csslam {

// The reference of devices that map together: at step k, the batch optimum of every
// device's measurements up to its step k (all devices stepping together; a device's
// landmarks are its own variables, as in its file) and every
// inter-device edge whose two poses have then arrived, each device's part expressed in
// that device's own frame (relative to its first pose). Devices that no arrived edge
// ties (directly or through others) are separate problems, each with its own gauge; the
// frame of a device does not depend on where the gauge is (relative-pose factors do not
// see a rigid motion of a whole component). Solved warm-started from step k-1's optimum
// to the tolerances of `options.solver`, a newly tied component first moved rigidly so
// that the tying edge holds (PseudoGroundTruthOptions::cache_dir is not used).
// `per_device[d]` gets device d's reference in its own keys, as ComputePseudoGroundTruth
// gives one device's.
Status ComputeJointGroundTruth(const MultiDeviceGraph& graph,
                               const PseudoGroundTruthOptions& options,
                               std::vector<PseudoGroundTruth>* per_device);

}  // namespace csslam

#endif  // CSSLAM_ESTIMATOR_JOINT_GROUND_TRUTH_H_
