#ifndef CSSLAM_NET_STEP_LOG_H_
#define CSSLAM_NET_STEP_LOG_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "base/status.h"
#include "net/codec.h"
#include "net/proto/csslam.pb.h"
#include "offload/messages.h"

namespace csslam {

// The write-ahead log of one device's session: every step the server accepts is
// appended (and, by policy, forced to disk) before it is acknowledged, so that a
// server killed at any instant restarts with every acknowledged step.
//
// File layout: the 8 bytes "CSSLAMWL", then records, each a little-endian uint32
// payload length, a uint32 CRC-32 (zlib) of the payload, and the payload: a
// serialized v1::LogRecord. The first record is the LogHeader (device id and
// configuration), then steps 0, 1, 2, ... in order.
enum class FsyncPolicy {
  kAlways,  ///< fdatasync before each acknowledgement: survives a power cut
  kNever,   ///< written to the OS only: survives a crash of the server, not of the OS
};

// "always" or "never".
Status ParseFsyncPolicy(const std::string& text, FsyncPolicy* policy);

// The interface a Session appends to. The file backend below is the default; a
// database backend (net/postgres_step_log.h, linked by csslam_server only) implements
// it too, so that a session's log outlives the server that wrote it.
class StepLog {
 public:
  // The file backend: creates `path` with the header (replacing any old file there).
  static Status Create(const std::string& path, const v1::LogHeader& header,
                       FsyncPolicy policy, std::unique_ptr<StepLog>* log);
  // The file backend: opens an existing, already verified log (ReadStepLog) for
  // appending at its end.
  static Status OpenForAppend(const std::string& path, std::int64_t valid_bytes,
                              FsyncPolicy policy, std::unique_ptr<StepLog>* log);
  virtual ~StepLog() = default;
  StepLog(const StepLog&) = delete;
  StepLog& operator=(const StepLog&) = delete;

  // Appends one step; on return it is durable as the backend promises (the file: in
  // the file, and on disk with kAlways; a database: committed). An error (disk full,
  // I/O, a lost connection) leaves the log ending at the last whole record.
  virtual Status Append(const StepMessage& step) = 0;
  // Where the log is, for messages (a file's path; a database log's name, never a
  // password). A file log is removed by this path when its session closes.
  virtual const std::string& path() const = 0;
  // True for a file log (OffloadService removes or sets aside files by path()).
  virtual bool is_file() const { return false; }

 protected:
  StepLog() = default;
};

// What a log held, and what was wrong with its end.
struct StepLogContents {
  v1::LogHeader header;
  std::vector<StepMessage> steps;  ///< steps 0 .. n-1, each decoded and checked
  std::int64_t valid_bytes = 0;    ///< the end of the last good record
  // Where each good record ends: [0] the header, [k + 1] step k.
  std::vector<std::int64_t> record_ends;
  std::int64_t file_bytes = 0;
  // Why the records stop before the end of the file ("" when they do not): a torn
  // record (a crash in the middle of a write), a bad checksum, an undecodable or
  // out-of-order step. Names the file and the byte offset.
  std::string tail_problem;
  // The file could not be opened or read (permissions, I/O): nothing about its
  // contents is known (the error names the file and the errno).
  bool unreadable = false;
};

// Reads and verifies a log. A file that cannot be opened or read (`unreadable`), or a
// bad file header or LogHeader, is an error; a bad record after the header ends the
// log there (`tail_problem`), and everything before it is returned.
Status ReadStepLog(const std::string& path, const CodecLimits& limits,
                   StepLogContents* contents);

// Cuts the file at `valid_bytes` (after ReadStepLog found a bad tail).
Status TruncateStepLog(const std::string& path, std::int64_t valid_bytes);

}  // namespace csslam

#endif  // CSSLAM_NET_STEP_LOG_H_
