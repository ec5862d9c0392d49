#ifndef CSSLAM_NET_SESSION_MAP_H_
#define CSSLAM_NET_SESSION_MAP_H_

#include <string>
#include <vector>

#include "datasets/pose_graph.h"
#include "base/status.h"
#include "net/codec.h"
#include "net/proto/csslam.pb.h"
#include "offload/messages.h"

namespace csslam {

// A session's whole map on disk, in two files of a directory:
//  - DEVICE_ID.g2o: every variable at the server's estimate and every edge, in the
//    order the steps brought them (any g2o tool reads it);
//  - DEVICE_ID.map: csslam's metadata (text): the device's configuration and, per
//    step, which poses, landmarks and edges (their original ids) it brought and which
//    variables the device held after it (as id ranges), so that a loaded map is the
//    same step stream, replayed from the saved estimate.
struct SessionMap {
  v1::LogHeader header;            ///< device id and configuration
  std::vector<StepMessage> steps;  ///< file_values: the saved estimate
};

// `steps`: the session's steps as received; `estimate`: the values (and types) of
// their variables; edges naming a variable absent from it are left out. Each file is
// written durably (net/durable_file.h): ok means both are whole on disk.
Status SaveSessionMap(const std::string& dir, const v1::LogHeader& header,
                      const std::vector<StepMessage>& steps, const PoseGraph& estimate);
// The two files' contents, as SaveSessionMap writes them (for a database's table).
Status FormatSessionMap(const v1::LogHeader& header, const std::vector<StepMessage>& steps,
                        const PoseGraph& estimate, std::string* g2o, std::string* map);
// Reads DIR/DEVICE_ID.{g2o,map}; errors name the file and line.
Status LoadSessionMap(const std::string& dir, const std::string& device_id,
                      const CodecLimits& limits, SessionMap* map);
// The same from the two files' contents (a database's table); `g2o_name` and
// `map_name` stand for the files in errors.
Status ParseSessionMap(const std::string& device_id, const std::string& g2o,
                       const std::string& g2o_name, const std::string& map_text,
                       const std::string& map_name, const CodecLimits& limits,
                       SessionMap* map);

// Sorted ids as ranges: "0-9,12,20-25" ("-" for none), and back.
std::string FormatIdRanges(std::vector<Key> ids);
Status ParseIdRanges(const std::string& text, std::size_t max_ids, std::vector<Key>* ids);

}  // namespace csslam

#endif  // CSSLAM_NET_SESSION_MAP_H_
