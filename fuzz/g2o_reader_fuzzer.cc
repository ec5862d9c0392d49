// libFuzzer target: ReadG2oFromString on arbitrary text, refusing or repairing
// information matrices (the last byte's low bit), and for every graph it accepts, the
// documented round trip: G2oToString reads back to the same graph.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <glog/logging.h>

#include "datasets/g2o_io.h"

namespace {

bool Close(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols()) return false;
  for (int i = 0; i < a.size(); ++i) {
    const double x = a.data()[i], y = b.data()[i];
    // Quaternions are normalized again on reading: an ulp or so may change.
    if (!(std::abs(x - y) <= 1e-9 * (1.0 + std::abs(x)))) return false;
  }
  return true;
}

void Fail(const std::string& what, const std::string& text) {
  std::fprintf(stderr, "g2o round trip: %s\n--- written:\n%s\n", what.c_str(), text.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  FLAGS_minloglevel = 2;
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  csslam::G2oReadOptions options;
  options.repair_information = size > 0 && (data[size - 1] & 1) != 0;
  csslam::PoseGraph graph;
  if (!csslam::ReadG2oFromString(text, "fuzz", options, &graph).ok()) return 0;
  const std::string written = csslam::G2oToString(graph);
  csslam::PoseGraph again;
  const csslam::Status status =
      csslam::ReadG2oFromString(written, "written", csslam::G2oReadOptions(), &again);
  if (!status.ok()) Fail("the output does not read back: " + status.message(), written);
  if (again.vertices.size() != graph.vertices.size() ||
      again.edges.size() != graph.edges.size() || again.fixed != graph.fixed) {
    Fail("vertex, edge or FIX counts differ", written);
  }
  for (const auto& [key, vertex] : graph.vertices) {
    const auto it = again.vertices.find(key);
    if (it == again.vertices.end() || it->second.type != vertex.type ||
        !Close(it->second.value, vertex.value)) {
      Fail("vertex " + std::to_string(key) + " differs", written);
    }
  }
  for (size_t i = 0; i < graph.edges.size(); ++i) {
    const csslam::Edge& a = graph.edges[i];
    const csslam::Edge& b = again.edges[i];
    if (a.from != b.from || a.to != b.to || a.type != b.type || a.kind != b.kind ||
        !Close(a.measurement, b.measurement) || !Close(a.information, b.information) ||
        !Close(a.sensor_offset, b.sensor_offset) || !Close(a.intrinsics, b.intrinsics)) {
      Fail("edge " + std::to_string(i) + " differs", written);
    }
  }
  return 0;
}
