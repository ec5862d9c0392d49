#ifndef CSSLAM_APPS_TOOL_H_
#define CSSLAM_APPS_TOOL_H_

#include <string>

#include <nlohmann/json.hpp>

namespace csslam {

// The exit status of every tool (stated in each tool's --help).
enum ExitCode : int {
  kExitSuccess = 0,
  kExitFailure = 1,  ///< at run time: bad data, a solver failure, a file not read or written
  kExitUsage = 2,    ///< an unknown flag, a malformed or out-of-range value, an argument
  kExitRefused = 3,  ///< refused by the server (csslam_device)
};

// The start of every tool's main(): parses the command line with gflags and sets glog
// up (to stderr). --help prints `usage`, the exit codes and the tool's own flags
// (those defined under apps/) with readable defaults; --helpfull every flag, gflags'
// and glog's included; --version the project's version: each exits 0. An unknown flag,
// a malformed value or a leftover argument exits 2. Returns -1 when the tool should go
// on, otherwise the exit status to return from main().
int InitTool(const char* name, const char* usage, int* argc, char*** argv);

// The name InitTool was given ("csslam_run").
const std::string& ToolName();

// Prints "TOOL: message" on stderr (on a line of its own) and returns `code`. Bytes
// that are neither printable nor UTF-8 (a binary file's) are shown as \xNN, not echoed.
int Fail(const std::string& message, int code);

// `text` with control characters (but newline and tab) and bytes that are not UTF-8
// written as \xNN.
std::string Printable(const std::string& text);

// The tool's own flags (InitTool's filter) with their types: numbers as numbers,
// booleans as booleans. A secret (--token) is never written: it is recorded as
// "(given)" or "".
nlohmann::ordered_json FlagSettingsJson();

// A double as the shortest text that reads back to the same value (1e-12, not
// 9.9999999999999998e-13).
std::string ShortestDouble(double value);

}  // namespace csslam

#endif  // CSSLAM_APPS_TOOL_H_
