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

class StepLog {
 public:
  // Creates `path` with the header (replacing any old file there).
  static Status Create(const std::string& path, const v1::LogHeader& header,
                       FsyncPolicy policy, std::unique_ptr<StepLog>* log);
  // Opens an existing, already verified log (ReadStepLog) for appending at its end.
  static Status OpenForAppend(const std::string& path, std::int64_t valid_bytes,
                              FsyncPolicy policy, std::unique_ptr<StepLog>* log);
  ~StepLog();
  StepLog(const StepLog&) = delete;
  StepLog& operator=(const StepLog&) = delete;

  // Appends one step; on return it is in the file (and on disk with kAlways). An error
  // (disk full, I/O) leaves the file ending at the last whole record.
  Status Append(const StepMessage& step);
  const std::string& path() const { return path_; }
  std::int64_t bytes() const { return bytes_; }

 private:
  StepLog(std::string path, int fd, std::int64_t bytes, FsyncPolicy policy);
  Status Write(const v1::LogRecord& record);

  const std::string path_;
  const int fd_;
  std::int64_t bytes_;  // the end of the last whole record
  const FsyncPolicy policy_;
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
