#ifndef CSSLAM_OFFLOAD_SERVER_TIME_TRACE_H_
#define CSSLAM_OFFLOAD_SERVER_TIME_TRACE_H_

#include <map>
#include <string>
#include <vector>

#include "datasets/status.h"

namespace csslam {

// The server's times as one run measured them, to replay in the simulation
// (`csslam_run --server_time=trace:FILE`): the same cycle and package times as a
// network run had, so that the two runtimes can be compared on equal terms.
//
// File (csslam_device writes it as DEVICE_ID_server_times.csv): a header line
// `kind,step,seconds`, then one line per summary or package the device received, in
// arrival order: `cycle,SERVER_STEP,SECONDS` (the back-end cycle that produced a
// summary) or `package,STEP,SECONDS` (the front end's time to build the package of
// STEP).
struct ServerTimeTrace {
  std::vector<double> cycle_s;     ///< in cycle order
  std::map<int, double> package_s;  ///< by step, for the packages that run built

  bool empty() const { return cycle_s.empty() && package_s.empty(); }
};

// Reads `path`; every bad line is refused with `path:line: what`.
Status ReadServerTimeTrace(const std::string& path, ServerTimeTrace* trace);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SERVER_TIME_TRACE_H_
