#ifndef CSSLAM_NET_MAP_TABLE_H_
#define CSSLAM_NET_MAP_TABLE_H_

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "base/status.h"
#include "datasets/multi_device.h"

namespace csslam {

// One shared map as csslam_server --maps_file defines it (docs/shared_maps.md).
struct MapDefinition {
  std::string name;
  std::vector<std::string> devices;  ///< member ids; a member's index is its position
  std::string inter_device_path;     ///< "" : no inter-device edges
  std::vector<InterDeviceEdge> edges;
  // The pose type of the edges (from the file's first edge); unset without edges.
  std::optional<VariableType> type;

  // A member's index, or -1.
  int IndexOf(const std::string& device_id) const;
};

// The maps a server serves. Each line of the file is
//   NAME DEVICE_ID[,DEVICE_ID...] [INTER_DEVICE_FILE]
// NAME as CheckMapName, the ids as CheckDeviceId (at most 64; device i is the file's
// DEVICE i, csslam_generate --kind=split's PREFIX.device<i>.g2o), INTER_DEVICE_FILE the
// map's inter-device edges (datasets/multi_device.h; a relative path is relative to the
// maps file's folder). Blank lines and '#' comments are skipped. A map or a device
// listed twice (a device belongs to one map at most), a bad name, id or edge file is an
// error naming FILE:LINE (and the edge file's own line).
class MapTable {
 public:
  static Status Read(const std::string& path, MapTable* table);
  static Status Parse(const std::string& text, const std::string& name,
                      const std::string& folder, MapTable* table);

  const MapDefinition* Find(const std::string& map) const;
  // The map `device_id` belongs to, or null.
  const MapDefinition* MapOf(const std::string& device_id) const;
  const std::map<std::string, MapDefinition>& maps() const { return maps_; }
  bool empty() const { return maps_.empty(); }

 private:
  std::map<std::string, MapDefinition> maps_;
  std::map<std::string, std::string> map_of_;  // device id -> map name
};

}  // namespace csslam

#endif  // CSSLAM_NET_MAP_TABLE_H_
