#include "datasets/g2o_io.h"

#include <glog/logging.h>

#include <Eigen/Eigenvalues>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <locale>
#include <map>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "datasets/initial_guess.h"
#include "datasets/pose_ops.h"
#include "datasets/text_parse.h"
#include "datasets/value_bounds.h"

namespace csslam {
namespace {

// An information matrix whose smallest eigenvalue is below this fraction of its
// largest is not positive definite: the bound the server's step validator uses too.
constexpr double kPositiveDefiniteRelativeTolerance = ValueBounds::kMinRelativeEigenvalue;
// A longer line is refused before it is split into fields (a g2o line has < 100).
constexpr size_t kMaxG2oLineBytes = 1 << 20;

const char kVertexSe2[] = "VERTEX_SE2";
const char kEdgeSe2[] = "EDGE_SE2";
const char kVertexSe3[] = "VERTEX_SE3:QUAT";
const char kEdgeSe3[] = "EDGE_SE3:QUAT";
const char kFix[] = "FIX";
// Landmarks (g2o's slam3d types) and their sensors.
const char kVertexPoint[] = "VERTEX_TRACKXYZ";
const char kEdgePosePoint[] = "EDGE_SE3_TRACKXYZ";
const char kParamsOffset[] = "PARAMS_SE3OFFSET";
// csslam's pixel observation (g2o's slam3d has none for VertexSE3/VertexPointXYZ),
// with g2o's camera parameter line.
const char kEdgePixel[] = "EDGE_SE3_XYZ_PIXEL";
const char kParamsCamera[] = "PARAMS_CAMERACALIB";

// A g2o parameter line: a sensor offset, and for a camera its intrinsics.
struct SensorParameters {
  Eigen::VectorXd offset;      // [x y z qx qy qz qw] in the body frame
  Eigen::VectorXd intrinsics;  // [fx fy cx cy]; empty for PARAMS_SE3OFFSET
  int line = 0;
};

bool IsIdentityOffset(const Eigen::VectorXd& offset) {
  return offset.size() == 0 ||
         (offset.head<3>().isZero(0.0) && offset.segment<3>(3).isZero(0.0) &&
          offset[6] == 1.0);
}

std::string EdgeName(Key from, Key to) {
  return std::to_string(from) + "->" + std::to_string(to);
}

std::string FormatDouble(double value) {
  std::ostringstream out;
  out.imbue(std::locale::classic());
  out << value;
  return out.str();
}

// Splits on any whitespace, so that tabs and the '\r' of CRLF files are
// harmless.
std::vector<std::string> SplitFields(const std::string& line) {
  std::vector<std::string> fields;
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && std::isspace(static_cast<unsigned char>(line[i])))
      ++i;
    const size_t start = i;
    while (i < line.size() &&
           !std::isspace(static_cast<unsigned char>(line[i])))
      ++i;
    if (i > start) fields.push_back(line.substr(start, i - start));
  }
  return fields;
}

// Parses the whole token as a finite double. `field` is the 1-based position
// after the tag, for the message. strtod follows the C locale, which this
// library never changes.
bool ParseNumber(const std::string& token, int field, double* value,
                 std::string* error) {
  const char* begin = token.c_str();
  char* end = nullptr;
  errno = 0;
  const double parsed = std::strtod(begin, &end);
  const std::string where =
      "field " + std::to_string(field) + " (" + QuoteToken(token) + ")";
  if (end == begin || end != begin + token.size()) {
    *error = where + " is not a number";
    return false;
  }
  if (std::isnan(parsed)) {
    *error = where + " is NaN";
    return false;
  }
  // strtod turns overflowing literals into inf with ERANGE; underflow to a tiny
  // or zero value is harmless and accepted.
  if (std::isinf(parsed)) {
    *error =
        where + (errno == ERANGE ? " overflows a double (inf)" : " is inf");
    return false;
  }
  *value = parsed;
  return true;
}

// Everything gathered while reading the lines; checks needing the whole file
// (edges may precede the vertices they use) run in Finish().
class G2oParser {
 public:
  G2oParser(const std::string& name, const G2oReadOptions& options)
      : name_(name), options_(options) {}

  Status ParseLine(const std::string& line, int line_number);
  Status Finish(PoseGraph* graph, G2oReadSummary* summary);

 private:
  Status Error(int line_number, const std::string& what) const {
    return Status::Error(name_ + ":" + std::to_string(line_number) + ": " +
                         what);
  }
  // Checks that the line's pose type agrees with the file's so far.
  Status CheckType(VariableType type, const std::string& tag, int line_number);
  // Parses fields[first, first + count) as numbers into `out`.
  Status ParseNumbers(const std::vector<std::string>& fields, int first,
                      int count, int line_number, Eigen::VectorXd* out) const;
  // Normalizes the quaternion stored at value[start..start+3] (x, y, z, w) of
  // `owner` (named in the message).
  Status NormalizeQuaternion(Eigen::VectorXd* value, int start,
                             const std::string& owner, int line_number);
  // Builds the full symmetric matrix from its upper triangle and checks (or
  // repairs) positive definiteness.
  Status BuildInformation(const Eigen::VectorXd& upper, int dimension, Key from,
                          Key to, int line_number,
                          Eigen::MatrixXd* information);

  Status ParseVertex(const std::vector<std::string>& fields, VariableType type,
                     int line_number);
  Status ParseEdge(const std::vector<std::string>& fields, VariableType type,
                   int line_number);
  Status ParseFix(const std::vector<std::string>& fields, int line_number);
  // EDGE_SE3_TRACKXYZ and EDGE_SE3_XYZ_PIXEL: from to param_id z info.
  Status ParseObservation(const std::vector<std::string>& fields,
                          EdgeKind kind, int line_number);
  Status ParseParameters(const std::vector<std::string>& fields,
                         bool camera, int line_number);
  // Resolves the edges' parameter ids and checks that observations go from a
  // pose to a landmark.
  Status FinishObservations();

  const std::string& name_;
  const G2oReadOptions& options_;
  std::optional<VariableType> type_;
  int type_line_ = 0;
  std::map<Key, Vertex> vertices_;
  std::map<Key, int> vertex_lines_;
  std::vector<Edge> edges_;
  std::vector<int> edge_lines_;
  std::map<Key, int> first_edge_lines_;  // the first edge line naming each id
  std::vector<std::pair<Key, int>> fixes_;
  std::map<Key, SensorParameters> parameters_;
  std::map<size_t, Key> edge_parameters_;  // edge index -> parameter id
  int repaired_ = 0;
  int normalized_quaternions_ = 0;
};

Status G2oParser::CheckType(VariableType type, const std::string& tag,
                            int line_number) {
  if (!type_.has_value()) {
    type_ = type;
    type_line_ = line_number;
    return Status::Ok();
  }
  if (*type_ != type) {
    return Error(line_number, tag + " mixes " + VariableTypeName(type) +
                                  " poses into a file of " +
                                  VariableTypeName(*type_) +
                                  " poses (first on line " +
                                  std::to_string(type_line_) + ")");
  }
  return Status::Ok();
}

Status G2oParser::ParseNumbers(const std::vector<std::string>& fields,
                               int first, int count, int line_number,
                               Eigen::VectorXd* out) const {
  out->resize(count);
  std::string error;
  for (int i = 0; i < count; ++i) {
    // fields[0] is the tag, so the index is also the 1-based field number.
    if (!ParseNumber(fields[first + i], first + i, &(*out)[i], &error)) {
      return Error(line_number, fields[0] + " " + error);
    }
  }
  return Status::Ok();
}

Status G2oParser::NormalizeQuaternion(Eigen::VectorXd* value, int start,
                                      const std::string& owner,
                                      int line_number) {
  auto q = value->segment<4>(start);
  const double norm = q.norm();
  // norm > 0 keeps a zero quaternion out even under a tolerance of 1 or more.
  if (!(std::abs(norm - 1.0) <= options_.quaternion_norm_tolerance) ||
      !(norm > 0.0)) {
    return Error(line_number,
                 "quaternion of " + owner + " has norm " + FormatDouble(norm) +
                     ", more than " +
                     FormatDouble(options_.quaternion_norm_tolerance) +
                     " away from 1");
  }
  if (norm != 1.0) {
    q /= norm;
    ++normalized_quaternions_;
  }
  return Status::Ok();
}

Status G2oParser::BuildInformation(const Eigen::VectorXd& upper, int dimension,
                                   Key from, Key to, int line_number,
                                   Eigen::MatrixXd* information) {
  Eigen::MatrixXd& m = *information;
  m.resize(dimension, dimension);
  int k = 0;
  for (int r = 0; r < dimension; ++r) {
    for (int c = r; c < dimension; ++c, ++k) m(r, c) = m(c, r) = upper[k];
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(m);
  if (solver.info() != Eigen::Success) {
    return Error(line_number, "information of edge " + EdgeName(from, to) +
                                  ": eigen-decomposition failed");
  }
  const Eigen::VectorXd& eigenvalues = solver.eigenvalues();  // ascending
  const double smallest = eigenvalues[0];
  const double largest = eigenvalues[dimension - 1];
  if (largest > 0.0 &&
      smallest > kPositiveDefiniteRelativeTolerance * largest) {
    return Status::Ok();
  }
  const std::string spectrum = "eigenvalues from " + FormatDouble(smallest) +
                               " to " + FormatDouble(largest);
  if (!options_.repair_information) {
    return Error(
        line_number,
        "information of edge " + EdgeName(from, to) +
            " is not positive definite (" + spectrum +
            "); --repair_information (G2oReadOptions::repair_information)"
            " clamps its eigenvalues instead");
  }
  // Without a positive eigenvalue there is no scale to clamp to: any repair
  // would invent the measurement's whole weight.
  if (!(largest > 0.0)) {
    return Error(line_number, "information of edge " + EdgeName(from, to) +
                                  " has no positive eigenvalue (" + spectrum +
                                  "); it cannot be repaired");
  }
  // Clamping the eigenvalues gives the nearest (Frobenius) positive-definite
  // matrix with the requested conditioning.
  const double floor = options_.repair_min_eigenvalue * largest;
  const Eigen::VectorXd clamped = eigenvalues.cwiseMax(floor);
  const Eigen::MatrixXd& v = solver.eigenvectors();
  m = v * clamped.asDiagonal() * v.transpose();
  m = (0.5 * (m + m.transpose())).eval();  // exact symmetry despite rounding
  ++repaired_;
  return Status::Ok();
}

Status G2oParser::ParseVertex(const std::vector<std::string>& fields,
                              VariableType type, int line_number) {
  const int expected = 1 + AmbientSize(type);
  const int got = static_cast<int>(fields.size()) - 1;
  if (got != expected) {
    return Error(line_number, fields[0] + " expects " +
                                  std::to_string(expected) + " fields, got " +
                                  std::to_string(got));
  }
  // A landmark has no pose type (its observations require SE(3) poses).
  Status status =
      IsPose(type) ? CheckType(type, fields[0], line_number) : Status::Ok();
  if (!status.ok()) return status;
  Key id = 0;
  std::string error;
  if (!ParseId(fields[1], &id, &error))
    return Error(line_number, fields[0] + " " + error);
  Vertex vertex;
  vertex.type = type;
  status =
      ParseNumbers(fields, 2, AmbientSize(type), line_number, &vertex.value);
  if (!status.ok()) return status;
  status = CheckCoordinateValues(vertex.value, "vertex " + std::to_string(id));
  if (!status.ok()) return Error(line_number, status.message());
  if (type == VariableType::kPose3) {
    status = NormalizeQuaternion(&vertex.value, 3,
                                 "vertex " + std::to_string(id), line_number);
    if (!status.ok()) return status;
  }
  const auto [previous, inserted] = vertex_lines_.emplace(id, line_number);
  if (!inserted) {
    return Error(line_number, "duplicate vertex " + std::to_string(id) +
                                  " (first defined on line " +
                                  std::to_string(previous->second) + ")");
  }
  vertices_.emplace(id, std::move(vertex));
  return Status::Ok();
}

Status G2oParser::ParseEdge(const std::vector<std::string>& fields,
                            VariableType type, int line_number) {
  const int ambient = AmbientSize(type);
  const int tangent = TangentSize(type);
  const int upper_size = tangent * (tangent + 1) / 2;
  const int expected = 2 + ambient + upper_size;
  const int got = static_cast<int>(fields.size()) - 1;
  if (got != expected) {
    return Error(line_number, fields[0] + " expects " +
                                  std::to_string(expected) + " fields, got " +
                                  std::to_string(got));
  }
  Status status = CheckType(type, fields[0], line_number);
  if (!status.ok()) return status;
  Edge edge;
  edge.type = type;
  std::string error;
  if (!ParseId(fields[1], &edge.from, &error) ||
      !ParseId(fields[2], &edge.to, &error)) {
    return Error(line_number, fields[0] + " " + error);
  }
  if (edge.from == edge.to) {
    return Error(line_number, "edge " + EdgeName(edge.from, edge.to) +
                                  " connects a vertex to itself");
  }
  status = ParseNumbers(fields, 3, ambient, line_number, &edge.measurement);
  if (!status.ok()) return status;
  if (type == VariableType::kPose3) {
    status = NormalizeQuaternion(&edge.measurement, 3,
                                 "edge " + EdgeName(edge.from, edge.to),
                                 line_number);
    if (!status.ok()) return status;
  }
  Eigen::VectorXd upper;
  status = ParseNumbers(fields, 3 + ambient, upper_size, line_number, &upper);
  if (!status.ok()) return status;
  status = BuildInformation(upper, tangent, edge.from, edge.to, line_number,
                            &edge.information);
  if (!status.ok()) return status;
  status = CheckEdgeValues(edge, "edge " + EdgeName(edge.from, edge.to));
  if (!status.ok()) return Error(line_number, status.message());
  first_edge_lines_.emplace(edge.from, line_number);
  first_edge_lines_.emplace(edge.to, line_number);
  edge.id = static_cast<std::int64_t>(edges_.size());
  edges_.push_back(std::move(edge));
  edge_lines_.push_back(line_number);
  return Status::Ok();
}

Status G2oParser::ParseObservation(const std::vector<std::string>& fields,
                                   EdgeKind kind, int line_number) {
  const int dimension = kind == EdgeKind::kPosePoint ? 3 : 2;
  const int upper_size = dimension * (dimension + 1) / 2;
  const int expected = 3 + dimension + upper_size;
  const int got = static_cast<int>(fields.size()) - 1;
  if (got != expected) {
    return Error(line_number, fields[0] + " expects " +
                                  std::to_string(expected) + " fields, got " +
                                  std::to_string(got));
  }
  // Landmarks are observed from SE(3) poses only.
  Status status = CheckType(VariableType::kPose3, fields[0], line_number);
  if (!status.ok()) return status;
  Edge edge;
  edge.type = VariableType::kPose3;
  edge.kind = kind;
  Key parameter = 0;
  std::string error;
  if (!ParseId(fields[1], &edge.from, &error) ||
      !ParseId(fields[2], &edge.to, &error) ||
      !ParseId(fields[3], &parameter, &error)) {
    return Error(line_number, fields[0] + " " + error);
  }
  if (edge.from == edge.to) {
    return Error(line_number, "edge " + EdgeName(edge.from, edge.to) +
                                  " connects a vertex to itself");
  }
  status = ParseNumbers(fields, 4, dimension, line_number, &edge.measurement);
  if (!status.ok()) return status;
  Eigen::VectorXd upper;
  status = ParseNumbers(fields, 4 + dimension, upper_size, line_number, &upper);
  if (!status.ok()) return status;
  status = BuildInformation(upper, dimension, edge.from, edge.to, line_number,
                            &edge.information);
  if (!status.ok()) return status;
  status = CheckEdgeValues(edge, "edge " + EdgeName(edge.from, edge.to));
  if (!status.ok()) return Error(line_number, status.message());
  first_edge_lines_.emplace(edge.from, line_number);
  first_edge_lines_.emplace(edge.to, line_number);
  edge.id = static_cast<std::int64_t>(edges_.size());
  edge_parameters_[edges_.size()] = parameter;
  edges_.push_back(std::move(edge));
  edge_lines_.push_back(line_number);
  return Status::Ok();
}

Status G2oParser::ParseParameters(const std::vector<std::string>& fields,
                                  bool camera, int line_number) {
  const int expected = camera ? 12 : 8;
  const int got = static_cast<int>(fields.size()) - 1;
  if (got != expected) {
    return Error(line_number, fields[0] + " expects " +
                                  std::to_string(expected) + " fields, got " +
                                  std::to_string(got));
  }
  Key id = 0;
  std::string error;
  if (!ParseId(fields[1], &id, &error))
    return Error(line_number, fields[0] + " " + error);
  SensorParameters sensor;
  sensor.line = line_number;
  Status status = ParseNumbers(fields, 2, 7, line_number, &sensor.offset);
  if (!status.ok()) return status;
  status = CheckCoordinateValues(sensor.offset, "parameter " + std::to_string(id) + " offset");
  if (!status.ok()) return Error(line_number, status.message());
  status = NormalizeQuaternion(&sensor.offset, 3,
                               "parameter " + std::to_string(id), line_number);
  if (!status.ok()) return status;
  if (camera) {
    status = ParseNumbers(fields, 9, 4, line_number, &sensor.intrinsics);
    if (!status.ok()) return status;
    status = CheckCoordinateValues(sensor.intrinsics,
                                   "parameter " + std::to_string(id) + " intrinsics");
    if (!status.ok()) return Error(line_number, status.message());
    if (!(sensor.intrinsics[0] > 0.0 && sensor.intrinsics[1] > 0.0)) {
      return Error(line_number, fields[0] + " " + std::to_string(id) +
                                    ": focal lengths must be positive");
    }
  }
  const auto [previous, inserted] = parameters_.emplace(id, sensor);
  if (!inserted) {
    return Error(line_number, "duplicate parameter " + std::to_string(id) +
                                  " (first defined on line " +
                                  std::to_string(previous->second.line) + ")");
  }
  return Status::Ok();
}

Status G2oParser::FinishObservations() {
  for (const auto& [e, parameter] : edge_parameters_) {
    Edge& edge = edges_[e];
    const auto it = parameters_.find(parameter);
    const bool camera = edge.kind == EdgeKind::kPixel;
    if (it == parameters_.end() || (it->second.intrinsics.size() > 0) != camera) {
      return Error(edge_lines_[e],
                   "edge " + EdgeName(edge.from, edge.to) + " refers to " +
                       (it == parameters_.end() ? "unknown parameter "
                                                : "a parameter of the wrong kind, ") +
                       std::to_string(parameter) + " (" +
                       (camera ? kParamsCamera : kParamsOffset) + " expected)");
    }
    if (!IsIdentityOffset(it->second.offset)) edge.sensor_offset = it->second.offset;
    edge.intrinsics = it->second.intrinsics;
    const auto from = vertices_.find(edge.from);
    const auto to = vertices_.find(edge.to);
    if (from == vertices_.end() || to == vertices_.end()) continue;  // reported later
    if (!IsPose(from->second.type) || to->second.type != VariableType::kPoint3) {
      return Error(edge_lines_[e], "edge " + EdgeName(edge.from, edge.to) +
                                       " must go from a pose to a landmark (" +
                                       kVertexPoint + ")");
    }
  }
  // Relative-pose edges between poses only.
  for (size_t e = 0; e < edges_.size(); ++e) {
    if (edges_[e].kind != EdgeKind::kRelativePose) continue;
    for (const Key end : {edges_[e].from, edges_[e].to}) {
      const auto it = vertices_.find(end);
      if (it != vertices_.end() && !IsPose(it->second.type)) {
        return Error(edge_lines_[e], "pose edge " +
                                         EdgeName(edges_[e].from, edges_[e].to) +
                                         " touches landmark " + std::to_string(end));
      }
    }
  }
  return Status::Ok();
}

Status G2oParser::ParseFix(const std::vector<std::string>& fields,
                           int line_number) {
  if (fields.size() < 2) {
    return Error(line_number, "FIX expects at least 1 field, got 0");
  }
  for (size_t i = 1; i < fields.size(); ++i) {
    Key id = 0;
    std::string error;
    if (!ParseId(fields[i], &id, &error))
      return Error(line_number, "FIX " + error);
    fixes_.emplace_back(id, line_number);
  }
  return Status::Ok();
}

Status G2oParser::ParseLine(const std::string& line, int line_number) {
  const std::vector<std::string> fields = SplitFields(line);
  if (fields.empty() || fields[0][0] == '#') return Status::Ok();
  const std::string& tag = fields[0];
  if (tag == kVertexSe2)
    return ParseVertex(fields, VariableType::kPose2, line_number);
  if (tag == kVertexSe3)
    return ParseVertex(fields, VariableType::kPose3, line_number);
  if (tag == kEdgeSe2)
    return ParseEdge(fields, VariableType::kPose2, line_number);
  if (tag == kEdgeSe3)
    return ParseEdge(fields, VariableType::kPose3, line_number);
  if (tag == kFix) return ParseFix(fields, line_number);
  if (tag == kVertexPoint)
    return ParseVertex(fields, VariableType::kPoint3, line_number);
  if (tag == kEdgePosePoint)
    return ParseObservation(fields, EdgeKind::kPosePoint, line_number);
  if (tag == kEdgePixel)
    return ParseObservation(fields, EdgeKind::kPixel, line_number);
  if (tag == kParamsOffset) return ParseParameters(fields, false, line_number);
  if (tag == kParamsCamera) return ParseParameters(fields, true, line_number);
  // Skipping unknown lines would silently drop constraints (other types).
  return Error(line_number, "unknown tag " + QuoteToken(tag) + " (supported: " +
                                kVertexSe2 + ", " + kEdgeSe2 + ", " +
                                kVertexSe3 + ", " + kEdgeSe3 + ", " +
                                kVertexPoint + ", " + kEdgePosePoint + ", " +
                                kEdgePixel + ", " + kParamsOffset + ", " +
                                kParamsCamera + ", " + kFix + ")");
}

Status G2oParser::Finish(PoseGraph* graph, G2oReadSummary* summary) {
  if (vertices_.empty() && edges_.empty()) {
    return Status::Error(name_ + ": no VERTEX or EDGE line");
  }
  const bool has_vertex_lines = !vertices_.empty();
  if (has_vertex_lines) {
    for (size_t e = 0; e < edges_.size(); ++e) {
      for (const Key end : {edges_[e].from, edges_[e].to}) {
        if (vertices_.count(end) == 0) {
          return Error(edge_lines_[e],
                       "edge " + EdgeName(edges_[e].from, edges_[e].to) +
                           " refers to unknown vertex " + std::to_string(end) +
                           " (no VERTEX line defines it)");
        }
      }
    }
  } else {
    if (!edge_parameters_.empty()) {
      return Error(edge_lines_[edge_parameters_.begin()->first],
                   "landmark observations need VERTEX lines (" +
                       std::string(kVertexPoint) + " and poses)");
    }
    // The vertex set is the ids the edges use; values are composed below.
    for (const auto& [id, line] : first_edge_lines_) {
      Vertex vertex;
      vertex.type = *type_;
      vertex.value = IdentityPose(*type_);
      vertices_.emplace(id, std::move(vertex));
    }
  }
  const Status observations = FinishObservations();
  if (!observations.ok()) return observations;
  std::set<Key> fixed;
  for (const auto& [id, line] : fixes_) {
    if (vertices_.count(id) == 0) {
      return Error(line, "FIX of unknown vertex " + std::to_string(id));
    }
    fixed.insert(id);
  }

  PoseGraph result;
  result.vertices = std::move(vertices_);
  result.edges = std::move(edges_);
  result.fixed = std::move(fixed);

  // A vertex without edges gets its own message (it may be the lowest id, which
  // would otherwise make every other vertex look disconnected).
  if (result.NumPoses() > 1) {
    for (const auto& [id, line] : vertex_lines_) {
      if (first_edge_lines_.count(id) == 0) {
        return Error(line, "vertex " + std::to_string(id) + " has no edge");
      }
    }
  }
  const std::vector<Key> unreachable = UnreachableVertices(result);
  if (!unreachable.empty()) {
    const Key id = unreachable.front();
    const auto vertex_line = vertex_lines_.find(id);
    const int line = vertex_line != vertex_lines_.end()
                         ? vertex_line->second
                         : first_edge_lines_.at(id);
    return Error(line, "vertex " + std::to_string(id) +
                           " is not connected to vertex " +
                           std::to_string(result.vertices.begin()->first) +
                           " (" + std::to_string(unreachable.size()) +
                           " vertices unreachable)");
  }

  std::string initialization = "file";
  if (!has_vertex_lines) {
    const Status status = InitializeByComposition(&result, &initialization);
    if (!status.ok()) return Status::Error(name_ + ": " + status.message());
  }

  if (repaired_ > 0) {
    LOG(WARNING) << name_ << ": repaired " << repaired_
                 << " information matrices that were not positive definite";
  }
  if (normalized_quaternions_ > 0) {
    VLOG(1) << name_ << ": normalized " << normalized_quaternions_
            << " near-unit quaternions";
  }
  if (summary != nullptr) {
    summary->vertices = result.NumPoses();
    summary->edges = static_cast<int>(result.edges.size());
    summary->fixed = static_cast<int>(result.fixed.size());
    summary->repaired_informations = repaired_;
    summary->initialization = initialization;
  }
  *graph = std::move(result);
  return Status::Ok();
}

// Shortest text that reads back to exactly the same double, locale-independent.
void AppendDouble(double value, std::string* out) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, result.ptr);
}

void AppendValues(const Eigen::VectorXd& values, std::string* out) {
  for (int i = 0; i < values.size(); ++i) {
    out->push_back(' ');
    AppendDouble(values[i], out);
  }
}

}  // namespace

Status ReadG2oFromString(const std::string& text, const std::string& name,
                         const G2oReadOptions& options, PoseGraph* graph,
                         G2oReadSummary* summary) {
  CHECK(graph != nullptr);
  *graph = PoseGraph();
  if (summary != nullptr) *summary = G2oReadSummary();
  if (!(options.repair_min_eigenvalue > 0.0 &&
        options.repair_min_eigenvalue <= 1.0)) {
    return Status::Error(
        name + ": G2oReadOptions::repair_min_eigenvalue must be in (0, 1]");
  }
  if (!(options.quaternion_norm_tolerance >= 0.0)) {
    return Status::Error(
        name + ": G2oReadOptions::quaternion_norm_tolerance must be >= 0");
  }
  G2oParser parser(name, options);
  int line_number = 0;
  size_t start = 0;
  while (start < text.size()) {
    size_t end = text.find('\n', start);
    if (end == std::string::npos) end = text.size();
    ++line_number;
    // Refused before it is split: a line of millions of fields would cost gigabytes.
    if (end - start > kMaxG2oLineBytes) {
      return Status::Error(name + ":" + std::to_string(line_number) + ": a line of " +
                           std::to_string(end - start) + " bytes, more than the " +
                           std::to_string(kMaxG2oLineBytes) + " a g2o line may have");
    }
    const Status status =
        parser.ParseLine(text.substr(start, end - start), line_number);
    if (!status.ok()) return status;
    start = end + 1;
  }
  return parser.Finish(graph, summary);
}

Status ReadG2o(const std::string& path, const G2oReadOptions& options,
               PoseGraph* graph, G2oReadSummary* summary) {
  CHECK(graph != nullptr);
  *graph = PoseGraph();
  if (summary != nullptr) *summary = G2oReadSummary();
  std::ifstream in(path, std::ios::binary);
  if (!in.is_open()) {
    return Status::Error("cannot open '" + path + "': " + std::strerror(errno));
  }
  std::string text;
  char buffer[1 << 16];
  // istream::read turns read errors (e.g. a directory) into badbit, not
  // exceptions.
  while (in.read(buffer, sizeof(buffer)) || in.gcount() > 0) {
    text.append(buffer, static_cast<size_t>(in.gcount()));
  }
  if (in.bad()) return Status::Error("cannot read '" + path + "'");
  return ReadG2oFromString(text, path, options, graph, summary);
}

std::string G2oToString(const PoseGraph& graph) {
  std::string out;
  // One parameter line per distinct sensor, numbered in order of first use.
  std::vector<std::pair<Eigen::VectorXd, Eigen::VectorXd>> sensors;
  std::vector<int> edge_sensor(graph.edges.size(), -1);
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    const Edge& edge = graph.edges[e];
    if (edge.kind == EdgeKind::kRelativePose) continue;
    Eigen::VectorXd offset = edge.sensor_offset;
    if (offset.size() == 0) offset = IdentityPose(VariableType::kPose3);
    int index = 0;
    while (index < static_cast<int>(sensors.size()) &&
           !(sensors[index].first == offset &&
             sensors[index].second.size() == edge.intrinsics.size() &&
             sensors[index].second == edge.intrinsics)) {
      ++index;
    }
    if (index == static_cast<int>(sensors.size())) {
      sensors.emplace_back(offset, edge.intrinsics);
      out += edge.intrinsics.size() > 0 ? kParamsCamera : kParamsOffset;
      out += ' ';
      out += std::to_string(index);
      AppendValues(offset, &out);
      AppendValues(edge.intrinsics, &out);
      out += '\n';
    }
    edge_sensor[e] = index;
  }
  for (const auto& [id, vertex] : graph.vertices) {
    CHECK_EQ(vertex.value.size(), AmbientSize(vertex.type)) << "vertex " << id;
    out += vertex.type == VariableType::kPose2   ? kVertexSe2
           : vertex.type == VariableType::kPose3 ? kVertexSe3
                                                 : kVertexPoint;
    out += ' ';
    out += std::to_string(id);
    AppendValues(vertex.value, &out);
    out += '\n';
  }
  for (size_t e = 0; e < graph.edges.size(); ++e) {
    const Edge& edge = graph.edges[e];
    const int tangent = ErrorSize(edge);
    CHECK_EQ(edge.measurement.size(), MeasurementSize(edge))
        << "edge " << EdgeName(edge.from, edge.to);
    CHECK(edge.information.rows() == tangent &&
          edge.information.cols() == tangent)
        << "edge " << EdgeName(edge.from, edge.to);
    switch (edge.kind) {
      case EdgeKind::kRelativePose:
        out += edge.type == VariableType::kPose2 ? kEdgeSe2 : kEdgeSe3;
        break;
      case EdgeKind::kPosePoint: out += kEdgePosePoint; break;
      case EdgeKind::kPixel: out += kEdgePixel; break;
    }
    out += ' ';
    out += std::to_string(edge.from);
    out += ' ';
    out += std::to_string(edge.to);
    if (edge_sensor[e] >= 0) {
      out += ' ';
      out += std::to_string(edge_sensor[e]);
    }
    AppendValues(edge.measurement, &out);
    for (int r = 0; r < tangent; ++r) {
      for (int c = r; c < tangent; ++c) {
        out += ' ';
        AppendDouble(edge.information(r, c), &out);
      }
    }
    out += '\n';
  }
  for (const Key id : graph.fixed) {
    out += kFix;
    out += ' ';
    out += std::to_string(id);
    out += '\n';
  }
  return out;
}

Status WriteG2o(const PoseGraph& graph, const std::string& path) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out.is_open()) {
    return Status::Error("cannot open '" + path +
                         "' for writing: " + std::strerror(errno));
  }
  const std::string text = G2oToString(graph);
  out.write(text.data(), static_cast<std::streamsize>(text.size()));
  out.close();
  if (out.fail()) return Status::Error("cannot write '" + path + "'");
  return Status::Ok();
}

}  // namespace csslam
