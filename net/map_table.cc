#include "net/map_table.h"

#include <filesystem>
#include <fstream>
#include <sstream>

#include "net/admission.h"

namespace csslam {
namespace {

constexpr int kMaxMapDevices = 64;

std::vector<std::string> Fields(const std::string& line, char separator) {
  std::vector<std::string> out;
  std::istringstream in(line);
  std::string field;
  if (separator == ' ') {
    while (in >> field) out.push_back(field);
  } else {
    while (std::getline(in, field, separator)) out.push_back(field);
  }
  return out;
}

Status ReadText(const std::string& path, std::string* text) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Status::Error("cannot read " + path);
  std::ostringstream bytes;
  bytes << in.rdbuf();
  if (in.bad()) return Status::Error("error reading " + path);
  *text = bytes.str();
  return Status::Ok();
}

// The pose type of the first edge line of an inter-device file (unset: none).
std::optional<VariableType> FirstEdgeType(const std::string& text) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    const std::vector<std::string> fields = Fields(line, ' ');
    if (fields.empty() || fields[0][0] == '#') continue;
    if (fields[0] == "EDGE_SE3:QUAT") return VariableType::kPose3;
    return VariableType::kPose2;  // anything else: the parser names the line
  }
  return std::nullopt;
}

}  // namespace

int MapDefinition::IndexOf(const std::string& device_id) const {
  for (size_t i = 0; i < devices.size(); ++i) {
    if (devices[i] == device_id) return static_cast<int>(i);
  }
  return -1;
}

Status MapTable::Read(const std::string& path, MapTable* table) {
  std::string text;
  const Status read = ReadText(path, &text);
  if (!read.ok()) return Status::Error("the maps file: " + read.message());
  const std::string folder = std::filesystem::path(path).parent_path().string();
  return Parse(text, path, folder, table);
}

Status MapTable::Parse(const std::string& text, const std::string& name,
                       const std::string& folder, MapTable* table) {
  *table = MapTable();
  std::istringstream in(text);
  int line_number = 0;
  std::map<std::string, int> map_line;
  for (std::string line; std::getline(in, line);) {
    ++line_number;
    const std::string where = name + ":" + std::to_string(line_number) + ": ";
    const std::vector<std::string> fields = Fields(line, ' ');
    if (fields.empty() || fields[0][0] == '#') continue;
    if (fields.size() < 2 || fields.size() > 3) {
      return Status::Error(where + "expected NAME DEVICE_ID[,DEVICE_ID...] [INTER_DEVICE_FILE], "
                           "got " + std::to_string(fields.size()) + " fields");
    }
    MapDefinition map;
    map.name = fields[0];
    if (const std::string bad = CheckMapName(map.name); !bad.empty()) {
      return Status::Error(where + bad);
    }
    if (const auto seen = map_line.find(map.name); seen != map_line.end()) {
      return Status::Error(where + "map " + map.name + " is listed twice (first on line " +
                           std::to_string(seen->second) + ")");
    }
    map.devices = Fields(fields[1], ',');
    if (map.devices.empty() || static_cast<int>(map.devices.size()) > kMaxMapDevices) {
      return Status::Error(where + "map " + map.name + " has " +
                           std::to_string(map.devices.size()) + " devices, must have 1 to " +
                           std::to_string(kMaxMapDevices));
    }
    for (const std::string& id : map.devices) {
      if (const std::string bad = CheckDeviceId(id); !bad.empty()) {
        return Status::Error(where + "'" + id.substr(0, 80) + "': " + bad);
      }
      if (const auto other = table->map_of_.find(id); other != table->map_of_.end()) {
        return Status::Error(where + "device " + id + " is already a member of map " +
                             other->second + " (a device belongs to one map at most)");
      }
      table->map_of_[id] = map.name;
    }
    if (fields.size() == 3) {
      std::filesystem::path edges = fields[2];
      if (edges.is_relative() && !folder.empty()) edges = std::filesystem::path(folder) / edges;
      map.inter_device_path = edges.string();
      std::string edges_text;
      const Status read = ReadText(map.inter_device_path, &edges_text);
      if (!read.ok()) return Status::Error(where + "map " + map.name + ": " + read.message());
      map.type = FirstEdgeType(edges_text);
      if (map.type.has_value()) {
        const Status parsed =
            ParseInterDeviceEdges(edges_text, map.inter_device_path,
                                  static_cast<int>(map.devices.size()), *map.type, &map.edges);
        if (!parsed.ok()) return Status::Error(where + "map " + map.name + ": " + parsed.message());
      }
    }
    map_line[map.name] = line_number;
    table->maps_[map.name] = std::move(map);
  }
  return Status::Ok();
}

const MapDefinition* MapTable::Find(const std::string& map) const {
  const auto it = maps_.find(map);
  return it == maps_.end() ? nullptr : &it->second;
}

const MapDefinition* MapTable::MapOf(const std::string& device_id) const {
  const auto it = map_of_.find(device_id);
  return it == map_of_.end() ? nullptr : Find(it->second);
}

}  // namespace csslam
