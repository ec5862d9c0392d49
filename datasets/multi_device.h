#ifndef CSSLAM_DATASETS_MULTI_DEVICE_H_
#define CSSLAM_DATASETS_MULTI_DEVICE_H_

#include <string>
#include <vector>

#include "base/status.h"
#include "datasets/g2o_io.h"
#include "datasets/pose_graph.h"

namespace csslam {

// A variable of one device of a shared map: the device's index and its own key.
struct DeviceKey {
  int device = 0;
  Key key = 0;
  bool operator==(const DeviceKey& other) const {
    return device == other.device && key == other.key;
  }
};

// A measurement between two devices' poses (a relative pose edge). `edge.from` and
// `edge.to` are the device-local keys of `from` and `to`; the measurement is the pose
// of `to` in the frame of pose `from`, as any g2o edge (frame-free: it needs no
// alignment of the two devices' frames).
struct InterDeviceEdge {
  DeviceKey from;
  DeviceKey to;
  Edge edge;
};

// A multi-device data set, as multi-robot pose-graph benchmarks build them: each
// device's own graph, in its own frame and with its own ids, and the edges between
// devices.
struct MultiDeviceGraph {
  std::vector<PoseGraph> devices;
  std::vector<InterDeviceEdge> inter_device;
};

// Cuts a pose graph (no landmarks) into `num_devices` consecutive segments of its
// id-ordered poses (sizes differ by at most one, the earlier segments the larger):
// device k gets segment k renumbered 0, 1, ... in order, re-anchored at its first pose
// (each value composed with the inverse of the first: a rigid motion, so every
// relative pose is unchanged, and the first pose is the identity); an edge inside a
// segment goes to its device, an edge between segments becomes an inter-device edge,
// each with its measurement and information unchanged, in file order. FIX lines are
// dropped (each device's gauge is its first pose). Fails on landmarks, on fewer poses
// than devices, or on num_devices < 1.
Status SplitGraph(const PoseGraph& graph, int num_devices, MultiDeviceGraph* split);

// The inter-device edge file (csslam_generate --kind=split writes it beside the
// devices' g2o files, and a map's server can be fed it): g2o EDGE_SE2 / EDGE_SE3:QUAT
// lines whose two ids are device-qualified, DEVICE:ID (the device's index, the vertex
// id in that device's file), then the measurement and the upper triangle of the
// information as in g2o:
//   EDGE_SE2 0:499 1:12 dx dy dtheta i11 i12 i13 i22 i23 i33
// '#' comment lines and blank lines are skipped. Numbers are written as the shortest
// text that reads back exactly.
std::string InterDeviceEdgesToString(const std::vector<InterDeviceEdge>& edges);
// Parses that text; `name` stands for the file in messages, which name the line.
// Every line is checked as a g2o edge line is (counts, finite numbers, a positive-
// definite information, unit quaternions) and its ids as DEVICE:ID with DEVICE in
// [0, num_devices) and the two endpoints distinct; pose types must agree with `type`.
Status ParseInterDeviceEdges(const std::string& text, const std::string& name,
                             int num_devices, VariableType type,
                             std::vector<InterDeviceEdge>* edges);
Status ReadInterDeviceEdges(const std::string& path, int num_devices, VariableType type,
                            std::vector<InterDeviceEdge>* edges);

// The files csslam_generate --kind=split --output=PREFIX writes, read back:
// PREFIX.device0.g2o ... PREFIX.device{K-1}.g2o (graphs of one pose type, landmarks
// allowed: csslam_generate --kind=vio --devices=K) and PREFIX.inter_device.txt, each
// edge's poses checked to exist (as poses). `num_devices` <= 0: as
// many as there are consecutive PREFIX.device<i>.g2o files (at least one). Errors name
// the file (and line).
Status ReadSplitFiles(const std::string& prefix, int num_devices, const G2oReadOptions& options,
                      MultiDeviceGraph* split);
// Keeps each device's first `poses` poses and the inter-device edges among them.
void KeepFirstPoses(Key poses, MultiDeviceGraph* split);

}  // namespace csslam

#endif  // CSSLAM_DATASETS_MULTI_DEVICE_H_
