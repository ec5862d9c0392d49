#include "datasets/multi_device.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>

#include <glog/logging.h>

#include "datasets/g2o_io.h"
#include "datasets/pose_ops.h"
#include "datasets/text_parse.h"

namespace csslam {

Status SplitGraph(const PoseGraph& graph, int num_devices, MultiDeviceGraph* split) {
  CHECK(split != nullptr);
  *split = MultiDeviceGraph();
  if (num_devices < 1) {
    return Status::Error("the number of devices must be >= 1, got " +
                         std::to_string(num_devices));
  }
  if (graph.NumLandmarks() > 0) {
    return Status::Error("only pose graphs can be split into devices; this one has " +
                         std::to_string(graph.NumLandmarks()) + " landmarks");
  }
  const std::vector<Key> order = graph.OrderedKeys();
  const int poses = static_cast<int>(order.size());
  if (poses < num_devices) {
    return Status::Error("cannot cut " + std::to_string(poses) + " poses into " +
                         std::to_string(num_devices) + " devices");
  }
  const VariableType type = graph.pose_type();
  std::map<Key, DeviceKey> owner;
  split->devices.resize(num_devices);
  int rank = 0;
  for (int device = 0; device < num_devices; ++device) {
    const int size = poses / num_devices + (device < poses % num_devices ? 1 : 0);
    const Eigen::VectorXd first = graph.vertices.at(order[rank]).value;
    for (int i = 0; i < size; ++i, ++rank) {
      const Key original = order[rank];
      owner[original] = DeviceKey{device, i};
      Vertex vertex;
      vertex.type = type;
      vertex.value = BetweenPoses(type, first, graph.vertices.at(original).value);
      split->devices[device].vertices.emplace(i, std::move(vertex));
    }
  }
  for (const Edge& edge : graph.edges) {
    const DeviceKey from = owner.at(edge.from);
    const DeviceKey to = owner.at(edge.to);
    Edge local = edge;
    local.from = from.key;
    local.to = to.key;
    if (from.device == to.device) {
      PoseGraph& device = split->devices[from.device];
      local.id = static_cast<std::int64_t>(device.edges.size());
      device.edges.push_back(std::move(local));
    } else {
      local.id = static_cast<std::int64_t>(split->inter_device.size());
      split->inter_device.push_back(InterDeviceEdge{from, to, std::move(local)});
    }
  }
  return Status::Ok();
}

namespace {

std::string Qualified(const DeviceKey& key) {
  return std::to_string(key.device) + ":" + std::to_string(key.key);
}

// DEVICE:ID, DEVICE in [0, num_devices).
bool ParseDeviceKey(const std::string& token, int num_devices, DeviceKey* key,
                    std::string* error) {
  const size_t colon = token.find(':');
  if (colon == std::string::npos) {
    *error = "id " + QuoteToken(token) + " is not device-qualified (DEVICE:ID)";
    return false;
  }
  Key device = 0;
  if (!ParseId(token.substr(0, colon), &device, error) ||
      !ParseId(token.substr(colon + 1), &key->key, error)) {
    return false;
  }
  if (device < 0 || device >= num_devices) {
    *error = "id " + QuoteToken(token) + " names device " + std::to_string(device) +
             ", not one of the " + std::to_string(num_devices);
    return false;
  }
  key->device = static_cast<int>(device);
  return true;
}

std::vector<std::string> Fields(const std::string& line) {
  std::istringstream in(line);
  std::vector<std::string> fields;
  for (std::string field; in >> field;) fields.push_back(field);
  return fields;
}

}  // namespace

std::string InterDeviceEdgesToString(const std::vector<InterDeviceEdge>& edges) {
  std::string out =
      "# csslam inter-device edges: g2o EDGE lines between device-qualified ids "
      "DEVICE:ID\n";
  for (const InterDeviceEdge& inter : edges) {
    // The g2o writer's own EDGE line, on two stand-in vertices 0 and 1.
    PoseGraph pair;
    pair.vertices[0] = Vertex{inter.edge.type, IdentityPose(inter.edge.type)};
    pair.vertices[1] = Vertex{inter.edge.type, IdentityPose(inter.edge.type)};
    Edge edge = inter.edge;
    edge.from = 0;
    edge.to = 1;
    pair.edges.push_back(edge);
    const std::string text = G2oToString(pair);
    const size_t start = text.find("EDGE");
    CHECK(start != std::string::npos);
    const size_t end = text.find('\n', start);
    std::vector<std::string> fields = Fields(text.substr(start, end - start));
    CHECK_GE(fields.size(), 3u);
    fields[1] = Qualified(inter.from);
    fields[2] = Qualified(inter.to);
    for (size_t i = 0; i < fields.size(); ++i) {
      if (i > 0) out.push_back(' ');
      out += fields[i];
    }
    out.push_back('\n');
  }
  return out;
}

Status ParseInterDeviceEdges(const std::string& text, const std::string& name,
                             int num_devices, VariableType type,
                             std::vector<InterDeviceEdge>* edges) {
  CHECK(edges != nullptr);
  edges->clear();
  std::istringstream in(text);
  int line_number = 0;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    const std::string where = name + ":" + std::to_string(line_number) + ": ";
    std::vector<std::string> fields = Fields(line);
    if (fields.empty() || fields[0][0] == '#') continue;
    const std::string& tag = fields[0];
    const VariableType line_type = tag == "EDGE_SE2"        ? VariableType::kPose2
                                   : tag == "EDGE_SE3:QUAT" ? VariableType::kPose3
                                                            : VariableType::kPoint3;
    if (line_type == VariableType::kPoint3) {
      return Status::Error(where + "expected EDGE_SE2 or EDGE_SE3:QUAT, got " +
                           QuoteToken(tag));
    }
    if (line_type != type) {
      return Status::Error(where + tag + " does not match the devices' pose type");
    }
    if (fields.size() < 3) return Status::Error(where + tag + " needs two ids");
    InterDeviceEdge inter;
    std::string error;
    if (!ParseDeviceKey(fields[1], num_devices, &inter.from, &error) ||
        !ParseDeviceKey(fields[2], num_devices, &inter.to, &error)) {
      return Status::Error(where + error);
    }
    if (inter.from == inter.to) {
      return Status::Error(where + "edge " + fields[1] + " -> " + fields[2] +
                           " connects a vertex to itself");
    }
    // The rest is checked as the g2o reader checks an edge line, on stand-in ids.
    fields[1] = "0";
    fields[2] = "1";
    std::string g2o_line;
    for (const std::string& field : fields) g2o_line += field + " ";
    PoseGraph pair;
    const Status parsed = ReadG2oFromString(g2o_line, "", G2oReadOptions(), &pair);
    if (!parsed.ok()) {
      // The reader's message starts ":1: " (its stand-in name and line).
      std::string message = parsed.message();
      const size_t cut = message.find(": ");
      if (cut != std::string::npos) message = message.substr(cut + 2);
      return Status::Error(where + message);
    }
    CHECK_EQ(pair.edges.size(), 1u);
    inter.edge = pair.edges.front();
    inter.edge.from = inter.from.key;
    inter.edge.to = inter.to.key;
    inter.edge.id = static_cast<std::int64_t>(edges->size());
    edges->push_back(std::move(inter));
  }
  return Status::Ok();
}

Status ReadInterDeviceEdges(const std::string& path, int num_devices, VariableType type,
                            std::vector<InterDeviceEdge>* edges) {
  std::ifstream in(path, std::ios::binary);
  if (!in.is_open()) {
    return Status::Error("cannot open '" + path + "': " + std::strerror(errno));
  }
  std::stringstream text;
  text << in.rdbuf();
  if (in.bad()) return Status::Error("cannot read '" + path + "'");
  return ParseInterDeviceEdges(text.str(), path, num_devices, type, edges);
}

Status ReadSplitFiles(const std::string& prefix, int num_devices, const G2oReadOptions& options,
                      MultiDeviceGraph* split) {
  *split = MultiDeviceGraph();
  const auto device_file = [&](int d) { return prefix + ".device" + std::to_string(d) + ".g2o"; };
  if (num_devices <= 0) {
    num_devices = 0;
    while (std::ifstream(device_file(num_devices)).good()) ++num_devices;
    if (num_devices == 0) return Status::Error("cannot read " + device_file(0));
  }
  for (int d = 0; d < num_devices; ++d) {
    split->devices.emplace_back();
    const Status status = ReadG2o(device_file(d), options, &split->devices.back());
    if (!status.ok()) return status;
    const PoseGraph& graph = split->devices.back();
    if (graph.NumPoses() == 0 || graph.pose_type() != split->devices.front().pose_type()) {
      return Status::Error(device_file(d) + ": device " + std::to_string(d) +
                           "'s graph needs poses of the others' pose type");
    }
  }
  const std::string edges = prefix + ".inter_device.txt";
  const Status status = ReadInterDeviceEdges(edges, num_devices,
                                             split->devices.front().pose_type(),
                                             &split->inter_device);
  if (!status.ok()) return status;
  for (const InterDeviceEdge& edge : split->inter_device) {
    for (const DeviceKey& end : {edge.from, edge.to}) {
      const auto& vertices = split->devices[end.device].vertices;
      const auto vertex = vertices.find(end.key);
      if (vertex == vertices.end() || !IsPose(vertex->second.type)) {
        return Status::Error(edges + ": device " + std::to_string(end.device) + " has no pose " +
                             std::to_string(end.key));
      }
    }
  }
  return Status::Ok();
}

void KeepFirstPoses(Key poses, MultiDeviceGraph* split) {
  for (PoseGraph& device : split->devices) {
    device = device.Prefix(static_cast<int>(std::min<Key>(poses, device.NumPoses())));
  }
  std::vector<InterDeviceEdge> kept;
  for (const InterDeviceEdge& edge : split->inter_device) {
    if (edge.from.key < poses && edge.to.key < poses) kept.push_back(edge);
  }
  split->inter_device = std::move(kept);
}

}  // namespace csslam
