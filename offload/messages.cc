#include "offload/messages.h"

namespace csslam {
namespace {

std::int64_t EdgeFloats(const Edge& edge) {
  const std::int64_t t = edge.information.rows();
  // A camera's offset and intrinsics travel with its observations.
  return edge.measurement.size() + t * (t + 1) / 2 + edge.sensor_offset.size() +
         edge.intrinsics.size();
}

}  // namespace

std::int64_t SummaryMessage::CountFloats() const {
  std::int64_t floats = 0;
  for (const Eigen::VectorXd& value : separator_values) floats += value.size();
  if (kind == Kind::kMarginal) {
    // Dense upper triangle and linear term; the linearization point is the
    // separator values already counted.
    const std::int64_t n = marginal.TangentDimension();
    floats += n * (n + 1) / 2 + n;
    for (const LinearizedMarginal& piece : sparse_priors) {
      const std::int64_t m = piece.TangentDimension();
      floats += m * (m + 1) / 2 + m;
    }
  }
  for (const Edge& edge : reloaded_edges) floats += EdgeFloats(edge);
  return floats;
}

std::int64_t LoopClosurePackage::CountFloats() const {
  std::int64_t floats = 0;
  for (const Edge& edge : edges) floats += EdgeFloats(edge);
  for (const Eigen::VectorXd& value : values) floats += value.size();
  const std::int64_t n = prior.TangentDimension();
  floats += n * (n + 1) / 2 + n;
  for (const LinearizedMarginal& piece : sparse_priors) {
    const std::int64_t m = piece.TangentDimension();
    floats += m * (m + 1) / 2 + m;
  }
  return floats;
}

}  // namespace csslam
