#ifndef CSSLAM_NET_DIRECTORY_LOCK_H_
#define CSSLAM_NET_DIRECTORY_LOCK_H_

#include <memory>
#include <string>

#include "base/status.h"

namespace csslam {

// An advisory lock on a directory that one process uses alone (a server's --wal_dir):
// an exclusive flock(2) on DIR/csslam_server.lock, which holds the holder's pid for
// the message of the next one. Released when the object is destroyed or the process
// ends, however it ends (the kernel drops the lock of a crashed holder, so the next
// server takes it over without a stale-lock check). The file itself stays.
class DirectoryLock {
 public:
  static constexpr const char* kFileName = "csslam_server.lock";

  // Creates `dir` if needed and takes its lock without waiting; an error when another
  // live process holds it (naming the directory and that process) or the file cannot
  // be opened.
  // `held` (optional) is set when the failure is another live holder (not an I/O error).
  static Status Acquire(const std::string& dir, std::unique_ptr<DirectoryLock>* lock,
                        bool* held = nullptr);
  ~DirectoryLock();
  DirectoryLock(const DirectoryLock&) = delete;
  DirectoryLock& operator=(const DirectoryLock&) = delete;

 private:
  explicit DirectoryLock(int fd) : fd_(fd) {}
  const int fd_;
};

}  // namespace csslam

#endif  // CSSLAM_NET_DIRECTORY_LOCK_H_
