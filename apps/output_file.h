#ifndef CSSLAM_APPS_OUTPUT_FILE_H_
#define CSSLAM_APPS_OUTPUT_FILE_H_

#include <string>

#include <nlohmann/json.hpp>

#include "base/status.h"

namespace csslam {

// Every file a tool writes goes through WriteOutputFile: `contents` go to a temporary
// file beside `path` (PATH.tmp.PID), every write and the close are checked, and the
// temporary is renamed over `path`, so that a reader sees the old file or the whole new
// one, never a cut one. A `path` that exists and is not a regular file (/dev/stdout,
// /dev/full, a pipe) is written in place. A failure names the file and the reason, and
// leaves no temporary behind.
Status WriteOutputFile(const std::string& path, const std::string& contents);

// `json` into `path` through WriteOutputFile, indented, with a final newline;
// non-finite numbers (a statistic of no samples) are written as null.
Status WriteJsonFile(const std::string& path, const nlohmann::ordered_json& json);

// Before any work: can `path` be written? Its folder exists and takes a new file (made
// and removed again), or `path` is an existing non-regular file that opens for writing;
// a folder is refused.
Status ProbeOutputFile(const std::string& path);

// Before any work: the folder exists (or is created) and takes a new file.
Status ProbeOutputDir(const std::string& dir);

}  // namespace csslam

#endif  // CSSLAM_APPS_OUTPUT_FILE_H_
