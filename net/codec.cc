#include "net/codec.h"

#include <cmath>
#include <string>

namespace csslam {
namespace {

template <typename Repeated>
void PutVector(const Eigen::VectorXd& v, Repeated* out) {
  out->Reserve(out->size() + static_cast<int>(v.size()));
  for (int i = 0; i < v.size(); ++i) out->Add(v[i]);
}

template <typename Repeated>
void PutKeys(const std::vector<Key>& keys, Repeated* out) {
  out->Reserve(static_cast<int>(keys.size()));
  for (const Key key : keys) out->Add(key);
}

// Row by row, the upper triangle (i <= j) of a symmetric matrix.
template <typename Repeated>
void PutUpper(const Eigen::MatrixXd& m, Repeated* out) {
  const int n = static_cast<int>(m.rows());
  out->Reserve(n * (n + 1) / 2);
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j) out->Add(m(i, j));
  }
}

void PutVectors(const std::vector<Eigen::VectorXd>& vectors, v1::Vectors* out) {
  for (const Eigen::VectorXd& v : vectors) {
    out->add_sizes(static_cast<std::uint32_t>(v.size()));
    PutVector(v, out->mutable_data());
  }
}

template <typename Repeated>
Status GetCount(const Repeated& in, const CodecLimits& limits, const std::string& where) {
  if (in.size() > limits.max_items) {
    return Status::Error(where + ": " + std::to_string(in.size()) + " entries, at most " +
                         std::to_string(limits.max_items));
  }
  return Status::Ok();
}

template <typename Repeated>
Status GetFinite(const Repeated& in, const std::string& where) {
  for (int i = 0; i < in.size(); ++i) {
    if (!std::isfinite(in.Get(i))) {
      return Status::Error(where + "[" + std::to_string(i) + "]: not a finite number");
    }
  }
  return Status::Ok();
}

template <typename Repeated>
Status GetVector(const Repeated& in, const CodecLimits& limits, int max_size,
                 const std::string& where, Eigen::VectorXd* out) {
  if (in.size() > max_size) {
    return Status::Error(where + ": " + std::to_string(in.size()) + " numbers, at most " +
                         std::to_string(max_size));
  }
  (void)limits;
  Status s = GetFinite(in, where);
  if (!s.ok()) return s;
  out->resize(in.size());
  for (int i = 0; i < in.size(); ++i) (*out)[i] = in.Get(i);
  return Status::Ok();
}

template <typename Repeated>
Status GetKeys(const Repeated& in, const CodecLimits& limits, const std::string& where,
               std::vector<Key>* out) {
  Status s = GetCount(in, limits, where);
  if (!s.ok()) return s;
  out->assign(in.begin(), in.end());
  return Status::Ok();
}

// A symmetric n x n matrix from its upper triangle.
template <typename Repeated>
Status GetUpper(const Repeated& in, std::int64_t n, const std::string& where,
                Eigen::MatrixXd* out) {
  const std::int64_t expected = n * (n + 1) / 2;
  if (in.size() != expected) {
    return Status::Error(where + ": " + std::to_string(in.size()) +
                         " numbers, expected " + std::to_string(expected) +
                         " (upper triangle of " + std::to_string(n) + "x" +
                         std::to_string(n) + ")");
  }
  Status s = GetFinite(in, where);
  if (!s.ok()) return s;
  out->resize(n, n);
  int k = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = i; j < n; ++j) {
      (*out)(i, j) = (*out)(j, i) = in.Get(k++);
    }
  }
  return Status::Ok();
}

Status GetVectors(const v1::Vectors& in, const CodecLimits& limits, const std::string& where,
                  std::vector<Eigen::VectorXd>* out) {
  Status s = GetCount(in.sizes(), limits, where + ".sizes");
  if (!s.ok()) return s;
  std::int64_t total = 0;
  for (int i = 0; i < in.sizes_size(); ++i) {
    if (in.sizes(i) > static_cast<std::uint32_t>(limits.max_vector_size)) {
      return Status::Error(where + ".sizes[" + std::to_string(i) + "]: " +
                           std::to_string(in.sizes(i)) + ", at most " +
                           std::to_string(limits.max_vector_size));
    }
    total += in.sizes(i);
  }
  if (total != in.data_size()) {
    return Status::Error(where + ".data: " + std::to_string(in.data_size()) +
                         " numbers, the sizes add up to " + std::to_string(total));
  }
  s = GetFinite(in.data(), where + ".data");
  if (!s.ok()) return s;
  out->clear();
  out->reserve(in.sizes_size());
  int offset = 0;
  for (int i = 0; i < in.sizes_size(); ++i) {
    Eigen::VectorXd v(in.sizes(i));
    for (int j = 0; j < v.size(); ++j) v[j] = in.data(offset + j);
    offset += static_cast<int>(v.size());
    out->push_back(std::move(v));
  }
  return Status::Ok();
}

template <typename Message, typename Repeated>
Status GetEdges(const Repeated& in, const CodecLimits& limits, const std::string& where,
                std::vector<Edge>* out) {
  Status s = GetCount(in, limits, where);
  if (!s.ok()) return s;
  out->clear();
  out->reserve(in.size());
  for (int i = 0; i < in.size(); ++i) {
    Edge edge;
    s = FromProto(in.Get(i), limits, where + "[" + std::to_string(i) + "]", &edge);
    if (!s.ok()) return s;
    out->push_back(std::move(edge));
  }
  return Status::Ok();
}

Status CheckSameCount(std::size_t a, std::size_t b, const std::string& where,
                      const char* what_a, const char* what_b) {
  if (a == b) return Status::Ok();
  return Status::Error(where + ": " + std::to_string(a) + " " + what_a + " but " +
                       std::to_string(b) + " " + what_b);
}

}  // namespace

Status VariableTypeFromWire(std::int32_t value, const std::string& where,
                            VariableType* type) {
  switch (value) {
    case static_cast<std::int32_t>(VariableType::kPose2):
    case static_cast<std::int32_t>(VariableType::kPose3):
    case static_cast<std::int32_t>(VariableType::kPoint3):
      *type = static_cast<VariableType>(value);
      return Status::Ok();
    default:
      return Status::Error(where + ": variable type " + std::to_string(value) +
                           " is not one this build knows");
  }
}

void ToProto(const Edge& edge, v1::Edge* out) {
  out->set_id(edge.id);
  out->set_from(edge.from);
  out->set_to(edge.to);
  out->set_type(static_cast<std::int32_t>(edge.type));
  PutVector(edge.measurement, out->mutable_measurement());
  out->set_information_dim(static_cast<std::uint32_t>(edge.information.rows()));
  PutUpper(edge.information, out->mutable_information_upper());
  out->set_kind(static_cast<std::int32_t>(edge.kind));
  PutVector(edge.sensor_offset, out->mutable_sensor_offset());
  PutVector(edge.intrinsics, out->mutable_intrinsics());
}

Status FromProto(const v1::Edge& in, const CodecLimits& limits, const std::string& where,
                 Edge* out) {
  const std::string at = where + " (edge " + std::to_string(in.id()) + ")";
  out->id = in.id();
  out->from = in.from();
  out->to = in.to();
  Status s = VariableTypeFromWire(in.type(), at + ".type", &out->type);
  if (!s.ok()) return s;
  s = GetVector(in.measurement(), limits, limits.max_vector_size, at + ".measurement",
                &out->measurement);
  if (!s.ok()) return s;
  if (in.information_dim() > static_cast<std::uint32_t>(limits.max_vector_size)) {
    return Status::Error(at + ".information_dim: " + std::to_string(in.information_dim()) +
                         ", at most " + std::to_string(limits.max_vector_size));
  }
  s = GetUpper(in.information_upper(), in.information_dim(), at + ".information_upper",
               &out->information);
  if (!s.ok()) return s;
  switch (in.kind()) {
    case static_cast<std::int32_t>(EdgeKind::kRelativePose):
    case static_cast<std::int32_t>(EdgeKind::kPosePoint):
    case static_cast<std::int32_t>(EdgeKind::kPixel):
      out->kind = static_cast<EdgeKind>(in.kind());
      break;
    default:
      return Status::Error(at + ".kind: " + std::to_string(in.kind()) +
                           " is not an edge kind this build knows");
  }
  s = GetVector(in.sensor_offset(), limits, limits.max_vector_size, at + ".sensor_offset",
                &out->sensor_offset);
  if (!s.ok()) return s;
  return GetVector(in.intrinsics(), limits, limits.max_vector_size, at + ".intrinsics",
                   &out->intrinsics);
}

void ToProto(const LinearizedMarginal& m, v1::Marginal* out) {
  PutKeys(m.keys, out->mutable_keys());
  for (const VariableType type : m.types) out->add_types(static_cast<std::int32_t>(type));
  PutVector(m.linearization_point, out->mutable_linearization_point());
  out->set_dimension(static_cast<std::uint32_t>(m.gradient.size()));
  PutUpper(m.information, out->mutable_information_upper());
  PutVector(m.gradient, out->mutable_gradient());
}

Status FromProto(const v1::Marginal& in, const CodecLimits& limits,
                 const std::string& where, LinearizedMarginal* out) {
  Status s = GetKeys(in.keys(), limits, where + ".keys", &out->keys);
  if (!s.ok()) return s;
  s = CheckSameCount(in.keys_size(), in.types_size(), where, "keys", "types");
  if (!s.ok()) return s;
  out->types.resize(in.types_size());
  std::int64_t ambient = 0, tangent = 0;
  for (int i = 0; i < in.types_size(); ++i) {
    s = VariableTypeFromWire(in.types(i), where + ".types[" + std::to_string(i) + "]",
                             &out->types[i]);
    if (!s.ok()) return s;
    ambient += AmbientSize(out->types[i]);
    tangent += TangentSize(out->types[i]);
  }
  if (in.dimension() > static_cast<std::uint32_t>(limits.max_marginal_dimension)) {
    return Status::Error(where + ".dimension: " + std::to_string(in.dimension()) +
                         ", at most " + std::to_string(limits.max_marginal_dimension));
  }
  if (in.dimension() != tangent) {
    return Status::Error(where + ".dimension: " + std::to_string(in.dimension()) +
                         ", its variables' tangent spaces add up to " +
                         std::to_string(tangent));
  }
  if (in.linearization_point_size() != ambient) {
    return Status::Error(where + ".linearization_point: " +
                         std::to_string(in.linearization_point_size()) +
                         " numbers, its variables need " + std::to_string(ambient));
  }
  s = GetVector(in.linearization_point(), limits, static_cast<int>(ambient),
                where + ".linearization_point", &out->linearization_point);
  if (!s.ok()) return s;
  if (in.gradient_size() != tangent) {
    return Status::Error(where + ".gradient: " + std::to_string(in.gradient_size()) +
                         " numbers, expected " + std::to_string(tangent));
  }
  s = GetVector(in.gradient(), limits, static_cast<int>(tangent), where + ".gradient",
                &out->gradient);
  if (!s.ok()) return s;
  return GetUpper(in.information_upper(), tangent, where + ".information_upper",
                  &out->information);
}

namespace {

// A sparsified prior's pieces (a summary's, a package's): `where`.sparse_priors[i].
Status GetSparsePriors(const google::protobuf::RepeatedPtrField<v1::Marginal>& in,
                       const CodecLimits& limits, const std::string& where,
                       std::vector<LinearizedMarginal>* out) {
  Status s = GetCount(in, limits, where + ".sparse_priors");
  if (!s.ok()) return s;
  out->assign(in.size(), LinearizedMarginal());
  for (int i = 0; i < in.size(); ++i) {
    s = FromProto(in.Get(i), limits, where + ".sparse_priors[" + std::to_string(i) + "]",
                  &(*out)[i]);
    if (!s.ok()) return s;
  }
  return Status::Ok();
}

}  // namespace

void ToProto(const StepMessage& step, v1::Step* out) {
  out->set_step(step.step);
  PutKeys(step.new_poses, out->mutable_new_poses());
  for (const Edge& edge : step.edges) ToProto(edge, out->add_edges());
  PutVectors(step.file_values, out->mutable_file_values());
  PutKeys(step.new_landmarks, out->mutable_new_landmarks());
  PutVectors(step.landmark_file_values, out->mutable_landmark_file_values());
  PutKeys(step.held, out->mutable_held());
}

Status FromProto(const v1::Step& in, const CodecLimits& limits, StepMessage* out) {
  const std::string where = "step " + std::to_string(in.step());
  if (in.step() < 0) return Status::Error(where + ".step: negative");
  out->step = in.step();
  Status s = GetKeys(in.new_poses(), limits, where + ".new_poses", &out->new_poses);
  if (!s.ok()) return s;
  s = GetEdges<v1::Edge>(in.edges(), limits, where + ".edges", &out->edges);
  if (!s.ok()) return s;
  s = GetVectors(in.file_values(), limits, where + ".file_values", &out->file_values);
  if (!s.ok()) return s;
  s = CheckSameCount(out->new_poses.size(), out->file_values.size(), where, "new poses",
                     "file values");
  if (!s.ok()) return s;
  s = GetKeys(in.new_landmarks(), limits, where + ".new_landmarks", &out->new_landmarks);
  if (!s.ok()) return s;
  s = GetVectors(in.landmark_file_values(), limits, where + ".landmark_file_values",
                 &out->landmark_file_values);
  if (!s.ok()) return s;
  s = CheckSameCount(out->new_landmarks.size(), out->landmark_file_values.size(), where,
                     "new landmarks", "landmark file values");
  if (!s.ok()) return s;
  return GetKeys(in.held(), limits, where + ".held", &out->held);
}

void ToProto(const SummaryMessage& summary, v1::Summary* out) {
  out->set_kind(static_cast<std::int32_t>(summary.kind));
  out->set_server_step(summary.server_step);
  PutKeys(summary.separators, out->mutable_separators());
  PutVectors(summary.separator_values, out->mutable_separator_values());
  if (!summary.marginal.empty()) ToProto(summary.marginal, out->mutable_marginal());
  for (const LinearizedMarginal& piece : summary.sparse_priors) {
    ToProto(piece, out->add_sparse_priors());
  }
  PutKeys(summary.reloaded, out->mutable_reloaded());
  for (const Edge& edge : summary.reloaded_edges) ToProto(edge, out->add_reloaded_edges());
}

Status FromProto(const v1::Summary& in, const CodecLimits& limits, SummaryMessage* out) {
  const std::string where = "summary of server step " + std::to_string(in.server_step());
  switch (in.kind()) {
    case static_cast<std::int32_t>(SummaryMessage::Kind::kBaseline):
    case static_cast<std::int32_t>(SummaryMessage::Kind::kMarginal):
      out->kind = static_cast<SummaryMessage::Kind>(in.kind());
      break;
    default:
      return Status::Error(where + ".kind: " + std::to_string(in.kind()) +
                           " is not a summary kind this build knows");
  }
  if (in.server_step() < -1) return Status::Error(where + ".server_step: below -1");
  out->server_step = in.server_step();
  Status s = GetKeys(in.separators(), limits, where + ".separators", &out->separators);
  if (!s.ok()) return s;
  s = GetVectors(in.separator_values(), limits, where + ".separator_values",
                 &out->separator_values);
  if (!s.ok()) return s;
  s = CheckSameCount(out->separators.size(), out->separator_values.size(), where,
                     "separators", "separator values");
  if (!s.ok()) return s;
  out->marginal = LinearizedMarginal();
  if (in.has_marginal()) {
    s = FromProto(in.marginal(), limits, where + ".marginal", &out->marginal);
    if (!s.ok()) return s;
  }
  s = GetSparsePriors(in.sparse_priors(), limits, where, &out->sparse_priors);
  if (!s.ok()) return s;
  s = GetKeys(in.reloaded(), limits, where + ".reloaded", &out->reloaded);
  if (!s.ok()) return s;
  return GetEdges<v1::Edge>(in.reloaded_edges(), limits, where + ".reloaded_edges",
                            &out->reloaded_edges);
}

void ToProto(const LoopClosurePackage& package, v1::LoopClosure* out) {
  out->set_step(package.step);
  for (const Edge& edge : package.edges) ToProto(edge, out->add_edges());
  PutKeys(package.variables, out->mutable_variables());
  PutVectors(package.values, out->mutable_values());
  if (!package.prior.empty()) ToProto(package.prior, out->mutable_prior());
  for (const LinearizedMarginal& piece : package.sparse_priors) {
    ToProto(piece, out->add_sparse_priors());
  }
}

Status FromProto(const v1::LoopClosure& in, const CodecLimits& limits,
                 LoopClosurePackage* out) {
  const std::string where = "loop-closure package of step " + std::to_string(in.step());
  if (in.step() < 0) return Status::Error(where + ".step: negative");
  out->step = in.step();
  Status s = GetEdges<v1::Edge>(in.edges(), limits, where + ".edges", &out->edges);
  if (!s.ok()) return s;
  s = GetKeys(in.variables(), limits, where + ".variables", &out->variables);
  if (!s.ok()) return s;
  s = GetVectors(in.values(), limits, where + ".values", &out->values);
  if (!s.ok()) return s;
  s = CheckSameCount(out->variables.size(), out->values.size(), where, "variables",
                     "values");
  if (!s.ok()) return s;
  out->prior = LinearizedMarginal();
  if (in.has_prior()) {
    s = FromProto(in.prior(), limits, where + ".prior", &out->prior);
    if (!s.ok()) return s;
  }
  return GetSparsePriors(in.sparse_priors(), limits, where, &out->sparse_priors);
}

}  // namespace csslam
