#include "net/session_map.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include "datasets/g2o_io.h"
#include "datasets/text_parse.h"
#include "net/durable_file.h"

namespace csslam {
namespace {

constexpr int kMapFormatVersion = 1;

std::string MapPath(const std::string& dir, const std::string& id, const char* ext) {
  return (std::filesystem::path(dir) / (id + ext)).string();
}

bool ParseKey(const std::string& text, Key* key) {
  std::string ignored;
  return ParseId(text, key, &ignored);
}

// A whole-token integer that fits an int.
bool ParseInt(const std::string& text, int* value) {
  Key parsed = 0;
  if (!ParseKey(text, &parsed) || parsed < std::numeric_limits<int>::min() ||
      parsed > std::numeric_limits<int>::max()) {
    return false;
  }
  *value = static_cast<int>(parsed);
  return true;
}

// "name=value" fields of one metadata line.
std::map<std::string, std::string> Fields(std::istringstream* in) {
  std::map<std::string, std::string> fields;
  std::string token;
  while (*in >> token) {
    const std::size_t eq = token.find('=');
    if (eq == std::string::npos) {
      fields[token] = "";
    } else {
      fields[token.substr(0, eq)] = token.substr(eq + 1);
    }
  }
  return fields;
}

}  // namespace

std::string FormatIdRanges(std::vector<Key> ids) {
  if (ids.empty()) return "-";
  std::sort(ids.begin(), ids.end());
  std::ostringstream out;
  for (std::size_t i = 0; i < ids.size();) {
    std::size_t j = i;
    while (j + 1 < ids.size() && ids[j + 1] == ids[j] + 1) ++j;
    if (i > 0) out << ',';
    out << ids[i];
    if (j > i) out << '-' << ids[j];
    i = j + 1;
  }
  return out.str();
}

Status ParseIdRanges(const std::string& text, std::size_t max_ids, std::vector<Key>* ids) {
  ids->clear();
  if (text == "-") return Status::Ok();
  std::istringstream in(text);
  std::string piece;
  while (std::getline(in, piece, ',')) {
    // A range "a-b"; a leading '-' is a negative id's sign, not a separator.
    const std::size_t dash = piece.find('-', 1);
    Key first = 0;
    Key last = 0;
    const bool ok = dash == std::string::npos
                        ? ParseKey(piece, &first) && ParseKey(piece, &last)
                        : ParseKey(piece.substr(0, dash), &first) &&
                              ParseKey(piece.substr(dash + 1), &last);
    if (!ok || last < first) return Status::Error("'" + piece + "' is not an id or a range a-b");
    // Unsigned: last - first of extreme ids must not overflow.
    if (static_cast<std::uint64_t>(last) - static_cast<std::uint64_t>(first) >=
        max_ids - ids->size()) {
      return Status::Error("more than " + std::to_string(max_ids) + " ids");
    }
    for (Key k = first;; ++k) {
      ids->push_back(k);
      if (k == last) break;
    }
  }
  if (!std::is_sorted(ids->begin(), ids->end()) ||
      std::adjacent_find(ids->begin(), ids->end()) != ids->end()) {
    return Status::Error("'" + text + "': ids must ascend without repeats");
  }
  return Status::Ok();
}

Status FormatSessionMap(const v1::LogHeader& header, const std::vector<StepMessage>& steps,
                        const PoseGraph& estimate, std::string* g2o, std::string* map) {
  const std::string& id = header.device_id();
  PoseGraph graph;
  graph.vertices = estimate.vertices;
  graph.fixed = estimate.fixed;
  std::ostringstream meta;
  meta << std::setprecision(std::numeric_limits<double>::max_digits10);
  meta << "# csslam session map: " << id << ".g2o holds the variables (the server's "
       << "estimate) and the edges, step by step\n"
       << "csslam_map " << kMapFormatVersion << "\n"
       << "device_id " << id << "\n"
       << "config " << header.config().config() << "\n"
       << "variable_type " << header.config().variable_type() << "\n"
       << "separator_size " << header.config().separator_size() << "\n"
       << "server_iterations " << header.config().server_iterations() << "\n"
       << "server_function_tolerance " << header.config().server_function_tolerance() << "\n"
       << "steps " << steps.size() << "\n";
  for (const StepMessage& step : steps) {
    std::vector<Edge> edges;
    for (const Edge& edge : step.edges) {
      if (graph.vertices.count(edge.from) > 0 && graph.vertices.count(edge.to) > 0) {
        edges.push_back(edge);
      }
    }
    std::sort(edges.begin(), edges.end(),
              [](const Edge& a, const Edge& b) { return a.id < b.id; });
    std::vector<Key> edge_ids;
    for (const Edge& edge : edges) edge_ids.push_back(edge.id);
    if (std::adjacent_find(edge_ids.begin(), edge_ids.end()) != edge_ids.end()) {
      return Status::Error("device " + id + " step " + std::to_string(step.step) +
                           ": two edges share an id; the map cannot name them apart");
    }
    meta << "step " << step.step << " poses=" << FormatIdRanges(step.new_poses)
         << " landmarks=" << FormatIdRanges(step.new_landmarks)
         << " edges=" << FormatIdRanges(edge_ids) << " held=" << FormatIdRanges(step.held)
         << "\n";
    graph.edges.insert(graph.edges.end(), edges.begin(), edges.end());
  }
  *g2o = G2oToString(graph);
  *map = meta.str();
  return Status::Ok();
}

Status SaveSessionMap(const std::string& dir, const v1::LogHeader& header,
                      const std::vector<StepMessage>& steps, const PoseGraph& estimate) {
  std::string g2o, map;
  Status status = FormatSessionMap(header, steps, estimate, &g2o, &map);
  if (!status.ok()) return status;
  std::error_code error;
  std::filesystem::create_directories(dir, error);
  if (error) return Status::Error("cannot create " + dir + ": " + error.message());
  const std::string& id = header.device_id();
  status = WriteFileDurably(MapPath(dir, id, ".g2o"), g2o);
  if (status.ok()) status = WriteFileDurably(MapPath(dir, id, ".map"), map);
  return status;
}

Status LoadSessionMap(const std::string& dir, const std::string& device_id,
                      const CodecLimits& limits, SessionMap* map) {
  *map = SessionMap();
  const std::string g2o_path = MapPath(dir, device_id, ".g2o");
  const std::string meta_path = MapPath(dir, device_id, ".map");
  std::string texts[2];
  for (int i = 0; i < 2; ++i) {
    const std::string& path = i == 0 ? g2o_path : meta_path;
    std::ifstream in(path, std::ios::binary);
    if (!in) return Status::Error("cannot open " + path);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    if (!in.good() && !in.eof()) return Status::Error("cannot read " + path);
    texts[i] = bytes.str();
  }
  return ParseSessionMap(device_id, texts[0], g2o_path, texts[1], meta_path, limits, map);
}

Status ParseSessionMap(const std::string& device_id, const std::string& g2o,
                       const std::string& g2o_path, const std::string& map_text,
                       const std::string& meta_path, const CodecLimits& limits,
                       SessionMap* map) {
  *map = SessionMap();
  PoseGraph graph;
  Status status = ReadG2oFromString(g2o, g2o_path, G2oReadOptions(), &graph);
  if (!status.ok()) return status;
  std::istringstream in(map_text);

  v1::LogHeader& header = map->header;
  header.set_device_id(device_id);
  std::size_t edge_at = 0;
  int declared_steps = -1;
  bool have_version = false;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const std::string where = meta_path + ":" + std::to_string(number);
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields_in(line);
    std::string tag;
    fields_in >> tag;
    std::string value;
    if (tag != "step") {
      fields_in >> value;
      std::string extra;
      if (value.empty() || (fields_in >> extra)) {
        return Status::Error(where + ": expected '" + tag + " VALUE'");
      }
    }
    const Status malformed = Status::Error(where + ": '" + line + "' has a malformed number");
    int number_value = 0;
    double real_value = 0.0;
    const bool is_int = ParseInt(value, &number_value);
    if (tag == "csslam_map") {
      if (!is_int) return malformed;
      if (number_value != kMapFormatVersion) {
        return Status::Error(where + ": map format " + value + ", this server reads " +
                             std::to_string(kMapFormatVersion));
      }
      have_version = true;
    } else if (tag == "device_id") {
      if (value != device_id) {
        return Status::Error(where + ": device_id " + value + " in the map of " + device_id);
      }
    } else if (tag == "config") {
      header.mutable_config()->set_config(value);
    } else if (tag == "variable_type") {
      if (!is_int) return malformed;
      header.mutable_config()->set_variable_type(number_value);
    } else if (tag == "separator_size") {
      if (!is_int) return malformed;
      header.mutable_config()->set_separator_size(number_value);
    } else if (tag == "server_iterations") {
      if (!is_int) return malformed;
      header.mutable_config()->set_server_iterations(number_value);
    } else if (tag == "server_function_tolerance") {
      if (!ParseReal(value, &real_value)) return malformed;
      header.mutable_config()->set_server_function_tolerance(real_value);
    } else if (tag == "steps") {
      if (!is_int) return malformed;
      declared_steps = number_value;
    } else if (tag == "step") {
      StepMessage step;
      std::string index;
      fields_in >> index;
      if (!ParseInt(index, &step.step)) return malformed;
      if (step.step != static_cast<int>(map->steps.size())) {
        return Status::Error(where + ": step " + index + " where step " +
                             std::to_string(map->steps.size()) + " belongs");
      }
      std::map<std::string, std::string> fields = Fields(&fields_in);
      std::vector<Key> edge_ids;
      for (const auto& [name, target] :
           std::vector<std::pair<std::string, std::vector<Key>*>>{
               {"poses", &step.new_poses}, {"landmarks", &step.new_landmarks},
               {"edges", &edge_ids}, {"held", &step.held}}) {
        if (fields.count(name) == 0) return Status::Error(where + ": no " + name + "=");
        const Status parsed = ParseIdRanges(fields[name], limits.max_items, target);
        if (!parsed.ok()) return Status::Error(where + ": " + name + ": " + parsed.message());
      }
      for (const std::vector<Key>* keys : {&step.new_poses, &step.new_landmarks}) {
        for (const Key key : *keys) {
          auto it = graph.vertices.find(key);
          if (it == graph.vertices.end()) {
            return Status::Error(where + ": variable " + std::to_string(key) + " is not in " +
                                 g2o_path);
          }
          (keys == &step.new_poses ? step.file_values : step.landmark_file_values)
              .push_back(it->second.value);
        }
      }
      if (edge_ids.size() > graph.edges.size() - edge_at) {
        return Status::Error(where + ": " + std::to_string(edge_ids.size()) +
                             " edges, but " + g2o_path + " has only " +
                             std::to_string(graph.edges.size() - edge_at) + " left");
      }
      for (const Key id : edge_ids) {
        Edge edge = graph.edges[edge_at++];
        edge.id = id;
        step.edges.push_back(std::move(edge));
      }
      map->steps.push_back(std::move(step));
    } else {
      return Status::Error(where + ": unknown line '" + tag + "'");
    }
  }
  if (!have_version) return Status::Error(meta_path + ": no csslam_map line");
  if (declared_steps != static_cast<int>(map->steps.size())) {
    return Status::Error(meta_path + ": says " + std::to_string(declared_steps) + " steps, has " +
                         std::to_string(map->steps.size()));
  }
  if (edge_at != graph.edges.size()) {
    return Status::Error(g2o_path + ": " + std::to_string(graph.edges.size() - edge_at) +
                         " edges no step of " + meta_path + " names");
  }
  return Status::Ok();
}

}  // namespace csslam
