#include "net/step_log.h"

#include <fcntl.h>
#include <unistd.h>
#include <zlib.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

namespace csslam {
namespace {

constexpr char kMagic[8] = {'C', 'S', 'S', 'L', 'A', 'M', 'W', 'L'};
constexpr std::uint32_t kLogFormatVersion = 1;
// A record larger than a message the link accepts cannot be ours.
constexpr std::uint32_t kMaxRecordBytes = 64u << 20;

void PutU32(std::uint32_t v, std::string* out) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

std::uint32_t GetU32(const std::string& in, std::int64_t at) {
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) {
    v |= static_cast<std::uint32_t>(static_cast<unsigned char>(in[at + i])) << (8 * i);
  }
  return v;
}

std::uint32_t Crc32(const char* data, std::size_t size) {
  return static_cast<std::uint32_t>(
      crc32(crc32(0L, Z_NULL, 0), reinterpret_cast<const Bytef*>(data),
            static_cast<uInt>(size)));
}

std::string Errno(const std::string& what, const std::string& path) {
  return what + " " + path + ": " + std::strerror(errno);
}

// Writes all of `data` (retrying short writes and interrupts).
bool WriteAll(int fd, const char* data, std::size_t size) {
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      return false;
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

// The file backend (the layout above).
class FileStepLog final : public StepLog {
 public:
  FileStepLog(std::string path, int fd, std::int64_t bytes, FsyncPolicy policy)
      : path_(std::move(path)), fd_(fd), bytes_(bytes), policy_(policy) {}
  ~FileStepLog() override { ::close(fd_); }
  Status Append(const StepMessage& step) override;
  const std::string& path() const override { return path_; }
  bool is_file() const override { return true; }
  Status Write(const v1::LogRecord& record);

 private:
  const std::string path_;
  const int fd_;
  std::int64_t bytes_;  // the end of the last whole record
  const FsyncPolicy policy_;
};

}  // namespace

Status ParseFsyncPolicy(const std::string& text, FsyncPolicy* policy) {
  if (text == "always") {
    *policy = FsyncPolicy::kAlways;
  } else if (text == "never") {
    *policy = FsyncPolicy::kNever;
  } else {
    return Status::Error("--fsync: '" + text + "', expected always or never");
  }
  return Status::Ok();
}

Status StepLog::Create(const std::string& path, const v1::LogHeader& header,
                       FsyncPolicy policy, std::unique_ptr<StepLog>* log) {
  // Written beside `path` and renamed over it: a session that still appends to the old
  // file (a device process replaced by a new one of the same id) writes to the old,
  // unlinked file, never into the new one.
  const std::string fresh = path + ".new";
  const int fd = ::open(fresh.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return Status::Error(Errno("cannot create", fresh));
  if (!WriteAll(fd, kMagic, sizeof(kMagic))) {
    const Status error = Status::Error(Errno("cannot write", fresh));
    ::close(fd);
    return error;
  }
  std::unique_ptr<FileStepLog> created(new FileStepLog(path, fd, sizeof(kMagic), policy));
  v1::LogRecord record;
  *record.mutable_header() = header;
  record.mutable_header()->set_format_version(kLogFormatVersion);
  Status status = created->Write(record);
  if (status.ok() && ::rename(fresh.c_str(), path.c_str()) != 0) {
    status = Status::Error(Errno("cannot rename " + fresh + " to", path));
  }
  if (status.ok() && policy == FsyncPolicy::kAlways) {
    // The rename itself must reach the disk before a step is acknowledged.
    const std::string dir = path.find('/') == std::string::npos
                                ? "."
                                : path.substr(0, path.rfind('/') + 1);
    const int dir_fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dir_fd < 0 || ::fsync(dir_fd) != 0) status = Status::Error(Errno("cannot sync", dir));
    if (dir_fd >= 0) ::close(dir_fd);
  }
  if (!status.ok()) {
    ::unlink(fresh.c_str());
    return status;
  }
  *log = std::move(created);
  return Status::Ok();
}

Status StepLog::OpenForAppend(const std::string& path, std::int64_t valid_bytes,
                              FsyncPolicy policy, std::unique_ptr<StepLog>* log) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) return Status::Error(Errno("cannot open", path));
  if (::lseek(fd, valid_bytes, SEEK_SET) != valid_bytes) {
    const Status error = Status::Error(Errno("cannot seek in", path));
    ::close(fd);
    return error;
  }
  log->reset(new FileStepLog(path, fd, valid_bytes, policy));
  return Status::Ok();
}

Status FileStepLog::Append(const StepMessage& step) {
  v1::LogRecord record;
  ToProto(step, record.mutable_step());
  return Write(record);
}

Status FileStepLog::Write(const v1::LogRecord& record) {
  std::string payload;
  if (!record.SerializeToString(&payload) || payload.size() > kMaxRecordBytes) {
    return Status::Error(path_ + ": a record of " + std::to_string(payload.size()) +
                         " bytes cannot be logged");
  }
  std::string framed;
  framed.reserve(8 + payload.size());
  PutU32(static_cast<std::uint32_t>(payload.size()), &framed);
  PutU32(Crc32(payload.data(), payload.size()), &framed);
  framed += payload;
  if (!WriteAll(fd_, framed.data(), framed.size())) {
    const Status error = Status::Error(Errno("cannot append to", path_));
    // Leave the file at its last whole record: a later append must not follow a torn one.
    if (::ftruncate(fd_, bytes_) == 0) ::lseek(fd_, bytes_, SEEK_SET);
    return error;
  }
  if (policy_ == FsyncPolicy::kAlways && ::fdatasync(fd_) != 0) {
    return Status::Error(Errno("cannot sync", path_));
  }
  bytes_ += static_cast<std::int64_t>(framed.size());
  return Status::Ok();
}

Status ReadStepLog(const std::string& path, const CodecLimits& limits,
                   StepLogContents* contents) {
  *contents = StepLogContents();
  std::string data;
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    contents->unreadable = true;
    return Status::Error(Errno("cannot open", path));
  }
  char chunk[1 << 16];
  while (true) {
    const ssize_t n = ::read(fd, chunk, sizeof(chunk));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const Status error = Status::Error(Errno("cannot read", path));
      ::close(fd);
      contents->unreadable = true;
      return error;
    }
    if (n == 0) break;
    data.append(chunk, static_cast<std::size_t>(n));
  }
  ::close(fd);
  contents->file_bytes = static_cast<std::int64_t>(data.size());
  if (data.size() < sizeof(kMagic) || data.compare(0, sizeof(kMagic), kMagic, sizeof(kMagic)) != 0) {
    return Status::Error(path + ": not a csslam write-ahead log (bad file header)");
  }
  std::int64_t at = sizeof(kMagic);
  const std::int64_t size = contents->file_bytes;
  bool have_header = false;
  while (at < size) {
    const std::string where = path + " at byte " + std::to_string(at);
    if (size - at < 8) {
      contents->tail_problem = where + ": a torn record header (" + std::to_string(size - at) +
                               " of 8 bytes)";
      break;
    }
    const std::uint32_t length = GetU32(data, at);
    const std::uint32_t crc = GetU32(data, at + 4);
    if (length > kMaxRecordBytes) {
      contents->tail_problem = where + ": a record length of " + std::to_string(length) +
                               " bytes (corrupt)";
      break;
    }
    if (size - at - 8 < static_cast<std::int64_t>(length)) {
      contents->tail_problem = where + ": a torn record (" + std::to_string(size - at - 8) +
                               " of " + std::to_string(length) + " bytes)";
      break;
    }
    const char* payload = data.data() + at + 8;
    if (Crc32(payload, length) != crc) {
      contents->tail_problem = where + ": checksum mismatch";
      break;
    }
    v1::LogRecord record;
    if (!record.ParseFromArray(payload, static_cast<int>(length))) {
      contents->tail_problem = where + ": an undecodable record";
      break;
    }
    if (!have_header) {
      if (!record.has_header()) return Status::Error(where + ": the first record is not a header");
      if (record.header().format_version() != kLogFormatVersion) {
        return Status::Error(where + ": log format version " +
                             std::to_string(record.header().format_version()) +
                             ", this server reads version " + std::to_string(kLogFormatVersion));
      }
      contents->header = record.header();
      have_header = true;
    } else {
      StepMessage step;
      Status decoded = record.has_step() ? FromProto(record.step(), limits, &step)
                                         : Status::Error("not a step");
      if (decoded.ok() && step.step != static_cast<int>(contents->steps.size())) {
        decoded = Status::Error("step " + std::to_string(step.step) + " where step " +
                                std::to_string(contents->steps.size()) + " belongs");
      }
      if (!decoded.ok()) {
        contents->tail_problem = where + ": " + decoded.message();
        break;
      }
      contents->steps.push_back(std::move(step));
    }
    at += 8 + length;
    contents->valid_bytes = at;
    contents->record_ends.push_back(at);
  }
  if (!have_header) {
    return Status::Error(path + ": no header record" +
                         (contents->tail_problem.empty() ? "" : " (" + contents->tail_problem + ")"));
  }
  return Status::Ok();
}

Status TruncateStepLog(const std::string& path, std::int64_t valid_bytes) {
  if (::truncate(path.c_str(), valid_bytes) != 0) {
    return Status::Error(Errno("cannot truncate", path));
  }
  return Status::Ok();
}

}  // namespace csslam
