#ifndef CSSLAM_OFFLOAD_SERVER_TIME_TRACE_H_
#define CSSLAM_OFFLOAD_SERVER_TIME_TRACE_H_

#include <map>
#include <string>
#include <vector>

#include "base/status.h"

namespace csslam {

// The clock of one network run, to replay in the simulation (`csslam_run
// --server_time=trace:FILE`): when the device took each step (a device that falls
// behind its real clock takes later steps late) and the server's cycle and package
// times, so that the two runtimes can be compared on equal terms.
//
// File (csslam_device writes it as DEVICE_ID_server_times.csv): a header line
// `kind,step,seconds`, then one line per summary or package the device received, in
// arrival order: `cycle,SERVER_STEP,SECONDS` (the back-end cycle that produced a
// summary) or `package,STEP,SECONDS` (the front end's time to build the package of
// STEP), and a line `step,STEP,SECONDS` per step (when the device took it, in seconds
// of the stream's clock since the start).
struct ServerTimeTrace {
  // The time of a cycle that integrated steps through `server_step`: the traced cycle
  // with the smallest server step >= it (the one that took those steps in the traced
  // run), else the last; negative when there are no cycles. By step, not by rank,
  // so that one cycle more or less early on does not shift every later time.
  double CycleTime(int server_step) const;

  std::map<int, double> cycle_s;    ///< by the cycle's server step (its newest step)
  std::map<int, double> package_s;  ///< by step, for the packages that run built
  std::map<int, double> step_s;     ///< by step: when the device took it

  bool empty() const { return cycle_s.empty() && package_s.empty() && step_s.empty(); }
};

// Reads `path`; every bad line is refused with `path:line: what`.
Status ReadServerTimeTrace(const std::string& path, ServerTimeTrace* trace);

}  // namespace csslam

#endif  // CSSLAM_OFFLOAD_SERVER_TIME_TRACE_H_
